#include "common/kinematics.h"

#include <algorithm>
#include <cmath>

namespace poise {
namespace {

// Rotation by angle about a unit axis (Rodrigues); the common x/y/z axes take the cheap path.
Eigen::Matrix3d axisRotation(const Eigen::Vector3d& u, double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  Eigen::Matrix3d R;
  if (u.x() == 1.0 || u.x() == -1.0) {
    const double ss = s * u.x();
    R << 1, 0, 0, 0, c, -ss, 0, ss, c;
  } else if (u.y() == 1.0 || u.y() == -1.0) {
    const double ss = s * u.y();
    R << c, 0, ss, 0, 1, 0, -ss, 0, c;
  } else if (u.z() == 1.0 || u.z() == -1.0) {
    const double ss = s * u.z();
    R << c, -ss, 0, ss, c, 0, 0, 0, 1;
  } else {
    const double t = 1.0 - c;
    R << t * u.x() * u.x() + c, t * u.x() * u.y() - s * u.z(), t * u.x() * u.z() + s * u.y(),
        t * u.x() * u.y() + s * u.z(), t * u.y() * u.y() + c, t * u.y() * u.z() - s * u.x(),
        t * u.x() * u.z() - s * u.y(), t * u.y() * u.z() + s * u.x(), t * u.z() * u.z() + c;
  }
  return R;
}

}  // namespace

KinematicsData::KinematicsData(const RobotModel& model)
    : X_W_link(model.links.size()),
      axis_W(model.links.size(), Eigen::Vector3d::Zero()),
      p_W_linkcom(model.links.size(), Eigen::Vector3d::Zero()),
      q(model.q_nominal),
      capsule_a_W(model.capsules.size()),
      capsule_b_W(model.capsules.size()),
      subtree_mc_W(model.links.size()),
      subtree_mass(model.links.size()) {
  for (int i = 0; i < static_cast<int>(model.links.size()); ++i)
    if (model.links[i].moved_by.any()) moving_links.push_back(i);
}

namespace {

Pose jointMotion(const Link& l, double q) {
  Pose X = l.X_parent_joint;
  switch (l.joint_type) {
    case JointType::kRevolute:
    case JointType::kContinuous: X.R = X.R * axisRotation(l.axis_J, q); break;
    case JointType::kPrismatic: X.p += X.R * (l.axis_J * q); break;
    case JointType::kFixed: break;
  }
  return X;
}

bool sameStance(const RobotModel& model, const KinematicsData& data, const Eigen::VectorXd& q) {
  for (const Link& l : model.links)
    if (l.q_index >= 0 && l.moved_by.none() && data.q[l.q_index] != q[l.q_index]) return false;
  return true;
}

// Every link: first in the root frame, then re-rooted at the base foot's sole.
void fullPass(const RobotModel& model, KinematicsData& data, const Eigen::VectorXd& q) {
  const size_t n = model.links.size();
  for (size_t i = 0; i < n; ++i) {
    const Link& l = model.links[i];
    data.X_W_link[i] = l.parent < 0 ? Pose{} : data.X_W_link[l.parent] * jointMotion(l, l.q_index >= 0 ? q[l.q_index] : 0.0);
  }
  const Foot& base = model.feet[0];
  const Pose X_W_root = (data.X_W_link[base.link] * base.X_L_sole).inverse();
  data.stance_mc_W.setZero();
  for (size_t i = 0; i < n; ++i) {
    const Link& l = model.links[i];
    data.X_W_link[i] = X_W_root * data.X_W_link[i];
    data.axis_W[i] = data.X_W_link[i].R * l.axis_J;
    data.p_W_linkcom[i] = data.X_W_link[i] * l.com_L;
    if (l.moved_by.none()) data.stance_mc_W += l.mass * data.p_W_linkcom[i];
  }
}

}  // namespace

void forwardKinematics(const RobotModel& model, KinematicsData& data, const Eigen::VectorXd& q) {
  POISE_DEMAND(q.size() == model.dof());
  if (!data.stance_cached || !sameStance(model, data, q)) {
    fullPass(model, data, q);
    data.stance_cached = true;
  } else {
    // The feet (and so W) are fixed: the moving links follow their parents directly in W.
    for (int i : data.moving_links) {
      const Link& l = model.links[i];
      data.X_W_link[i] = data.X_W_link[l.parent] * jointMotion(l, l.q_index >= 0 ? q[l.q_index] : 0.0);
      data.axis_W[i] = data.X_W_link[i].R * l.axis_J;
      data.p_W_linkcom[i] = data.X_W_link[i] * l.com_L;
    }
  }
  data.q = q;
  Eigen::Vector3d mc = data.stance_mc_W;
  for (int i : data.moving_links) mc += model.links[i].mass * data.p_W_linkcom[i];
  data.com_W = mc / model.total_mass;
}

Eigen::Vector3d endEffectorPosition(const RobotModel& model, const KinematicsData& data, int ee) {
  const EndEffector& e = model.end_effectors[ee];
  return data.X_W_link[e.link] * e.p_L_tip;
}

void pointJacobian(const RobotModel& model, const KinematicsData& data, int link, const Eigen::Vector3d& p_W,
                   Eigen::Ref<Eigen::MatrixXd> J) {
  POISE_DEMAND(J.rows() == 3 && J.cols() == model.numActuated());
  const ActuatedMask& moved_by = model.links[link].moved_by;
  for (int a = 0; a < model.numActuated(); ++a) {
    if (!moved_by.test(a)) {
      J.col(a).setZero();
      continue;
    }
    const int k = model.joints[model.actuated[a]].link;
    if (model.links[k].joint_type == JointType::kPrismatic)
      J.col(a) = data.axis_W[k];
    else
      J.col(a) = data.axis_W[k].cross(p_W - data.X_W_link[k].p);
  }
}

void endEffectorJacobian(const RobotModel& model, const KinematicsData& data, int ee, Eigen::Ref<Eigen::MatrixXd> J) {
  pointJacobian(model, data, model.end_effectors[ee].link, endEffectorPosition(model, data, ee), J);
}

void comJacobian(const RobotModel& model, KinematicsData& data, Eigen::Ref<Eigen::MatrixXd> J) {
  POISE_DEMAND(J.rows() == 3 && J.cols() == model.numActuated());
  const int n = static_cast<int>(model.links.size());
  for (int i = 0; i < n; ++i) {
    data.subtree_mass[i] = model.links[i].mass;
    data.subtree_mc_W[i] = model.links[i].mass * data.p_W_linkcom[i];
  }
  for (int i = n - 1; i > 0; --i) {  // children follow parents, so a reverse sweep accumulates subtrees
    const int p = model.links[i].parent;
    data.subtree_mass[p] += data.subtree_mass[i];
    data.subtree_mc_W[p] += data.subtree_mc_W[i];
  }
  for (int a = 0; a < model.numActuated(); ++a) {
    const int k = model.joints[model.actuated[a]].link;
    if (model.links[k].joint_type == JointType::kPrismatic)
      J.col(a) = data.axis_W[k] * (data.subtree_mass[k] / model.total_mass);
    else
      J.col(a) = data.axis_W[k].cross(data.subtree_mc_W[k] - data.subtree_mass[k] * data.X_W_link[k].p) / model.total_mass;
  }
}

double robotHeight(const RobotModel& model, KinematicsData& data) {
  double top = 0.0;
  for (const Pose& X : data.X_W_link) top = std::max(top, X.p.z());
  for (const Capsule& c : model.capsules) {
    const Pose& X = data.X_W_link[c.link];
    top = std::max({top, (X * c.a_L).z() + c.radius, (X * c.b_L).z() + c.radius});
  }
  return top;
}

}  // namespace poise
