#include "bench/kdl_chain.h"

#include <algorithm>

#include "common/kinematics.h"

namespace poise::bench {
namespace {

KDL::Frame toKdl(const Pose& X) {
  const Eigen::Matrix3d& R = X.R;
  return KDL::Frame(KDL::Rotation(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)),
                    KDL::Vector(X.p.x(), X.p.y(), X.p.z()));
}

}  // namespace

KdlArmChain::KdlArmChain(const RobotModel& m, int ee) {
  // W -> root is fixed in double support: take it from FK at the stance.
  KinematicsData data(m);
  forwardKinematics(m, data, m.q_nominal);
  chain_.addSegment(KDL::Segment("W_to_root", KDL::Joint(KDL::Joint::None), toKdl(data.X_W_link[0])));
  std::vector<int> path;
  for (int l = m.end_effectors[ee].link; l > 0; l = m.links[l].parent) path.push_back(l);
  std::reverse(path.begin(), path.end());
  for (int l : path) {
    const Link& link = m.links[l];
    const auto it = link.q_index < 0 ? m.actuated.end() : std::find(m.actuated.begin(), m.actuated.end(), link.q_index);
    if (it == m.actuated.end()) {
      // Fixed, or a movable joint that is not actuated: frozen at its stance value.
      Pose X = link.X_parent_joint;
      if (link.q_index >= 0 && link.joint_type != JointType::kFixed) {
        const double qs = m.q_nominal[link.q_index];
        if (link.joint_type == JointType::kPrismatic) X.p += X.R * (link.axis_J * qs);
        else X.R = X.R * Eigen::AngleAxisd(qs, link.axis_J).toRotationMatrix();
      }
      chain_.addSegment(KDL::Segment(link.name + "_fixed", KDL::Joint(KDL::Joint::None), toKdl(X)));
      continue;
    }
    // Joint frame first (fixed), then the rotation about the axis in that frame.
    chain_.addSegment(KDL::Segment(link.name + "_origin", KDL::Joint(KDL::Joint::None), toKdl(link.X_parent_joint)));
    const KDL::Vector axis(link.axis_J.x(), link.axis_J.y(), link.axis_J.z());
    const KDL::Joint::JointType type = link.joint_type == JointType::kPrismatic ? KDL::Joint::TransAxis : KDL::Joint::RotAxis;
    chain_.addSegment(KDL::Segment(link.name, KDL::Joint(link.joint_name, KDL::Vector::Zero(), axis, type), KDL::Frame::Identity()));
    action_index_.push_back(static_cast<int>(it - m.actuated.begin()));
  }
  const Eigen::Vector3d& tip = m.end_effectors[ee].p_L_tip;
  chain_.addSegment(KDL::Segment("tip", KDL::Joint(KDL::Joint::None), KDL::Frame(KDL::Vector(tip.x(), tip.y(), tip.z()))));
  Eigen::Matrix<double, 6, 1> L;
  L << 1, 1, 1, 0, 0, 0;  // position only: the hand's orientation is free
  lma_ = std::make_unique<KDL::ChainIkSolverPos_LMA>(chain_, L, 1e-12, 500, 1e-15);
  fk_ = std::make_unique<KDL::ChainFkSolverPos_recursive>(chain_);
}

int KdlArmChain::solve(const Eigen::VectorXd& q_start, const Eigen::Vector3d& goal, Eigen::VectorXd* q_out) {
  const unsigned nj = chain_.getNrOfJoints();
  KDL::JntArray q0(nj), q1(nj);
  for (unsigned j = 0; j < nj; ++j) q0(j) = q_start[action_index_[j]];
  const int rc = lma_->CartToJnt(q0, KDL::Frame(KDL::Vector(goal.x(), goal.y(), goal.z())), q1);
  *q_out = q_start;
  for (unsigned j = 0; j < nj; ++j) (*q_out)[action_index_[j]] = q1(j);
  return rc;
}

Eigen::Vector3d KdlArmChain::handPosition(const Eigen::VectorXd& q_act) {
  const unsigned nj = chain_.getNrOfJoints();
  KDL::JntArray q(nj);
  for (unsigned j = 0; j < nj; ++j) q(j) = q_act[action_index_[j]];
  KDL::Frame f;
  fk_->JntToCart(q, f);
  return Eigen::Vector3d(f.p.x(), f.p.y(), f.p.z());
}

}  // namespace poise::bench
