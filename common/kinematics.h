// Kinematics: forward kinematics, end-effector positions, position Jacobians and the whole-body
// centre of mass, all in the world frame W (centre of the base foot's sole, z up).
//
// Contract: free functions over (const RobotModel&, KinematicsData&). KinematicsData is the
// per-thread workspace (never shared between threads); forwardKinematics() fills it for one full
// configuration q (size model.dof()), and every other function reads what the last call left.
// Jacobians are with respect to the actuated joints, in action order (3 x model.numActuated()).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "common/robot_model.h"

namespace poise {

struct KinematicsData {
  explicit KinematicsData(const RobotModel& model);

  std::vector<Pose> X_W_link;             // every link frame in W
  std::vector<Eigen::Vector3d> axis_W;    // axis of each link's parent joint in W (unit; unused for fixed)
  std::vector<Eigen::Vector3d> p_W_linkcom;  // each link's centre of mass in W
  Eigen::Vector3d com_W = Eigen::Vector3d::Zero();  // whole-body centre of mass in W
  Eigen::VectorXd q;                      // the configuration these values belong to
  // Capsule end points in W, filled by the self-collision functions.
  std::vector<Eigen::Vector3d> capsule_a_W, capsule_b_W;
  std::vector<double> capsule_bound_radius;  // bounding-sphere radius per capsule (frame independent)
  // Scratch for comJacobian: mass-weighted CoM sums and masses of each subtree.
  std::vector<Eigen::Vector3d> subtree_mc_W;
  std::vector<double> subtree_mass;
  // Cache of the links no actuated joint moves: valid while the non-actuated entries of q equal
  // those of the last full pass, so a step of the policy recomputes only the moving links.
  bool stance_cached = false;
  Eigen::Vector3d stance_mc_W = Eigen::Vector3d::Zero();  // sum of mass * CoM over those links
  std::vector<int> moving_links;
};

// Fills data for q. q must have model.dof() entries (checked: invariant).
void forwardKinematics(const RobotModel& model, KinematicsData& data, const Eigen::VectorXd& q);

// Position of end effector `ee` (index into model.end_effectors) tip in W.
Eigen::Vector3d endEffectorPosition(const RobotModel& model, const KinematicsData& data, int ee);

// d p_W_tip / d q_actuated, 3 x numActuated.
void endEffectorJacobian(const RobotModel& model, const KinematicsData& data, int ee, Eigen::Ref<Eigen::MatrixXd> J_W_tip);

// Jacobian of a point fixed on `link` (given in W) with respect to the actuated joints.
void pointJacobian(const RobotModel& model, const KinematicsData& data, int link, const Eigen::Vector3d& p_W,
                   Eigen::Ref<Eigen::MatrixXd> J_W_point);

// d com_W / d q_actuated, 3 x numActuated.
void comJacobian(const RobotModel& model, KinematicsData& data, Eigen::Ref<Eigen::MatrixXd> J_W_com);

// Height of the robot: highest link origin or capsule point above the sole plane (m).
double robotHeight(const RobotModel& model, KinematicsData& data);

}  // namespace poise
