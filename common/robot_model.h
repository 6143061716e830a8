// RobotModel: the immutable description of one robot, built from a URDF (parsed by urdfdom) and a
// robot config YAML (docs/robot_config.md).
//
// Contract:
// - Built once by loadRobotModel(), then shared read-only (std::shared_ptr<const RobotModel>) by
//   every thread; all per-thread state lives in KinematicsData (kinematics.h).
// - Links are in topological order (parent before child, root first). Every movable URDF joint
//   (revolute, continuous, prismatic) owns one entry of the full configuration q (size dof());
//   the policy acts on the actuated subset, in `actuated` order (size numActuated()).
// - The world frame W is the centre of the base foot's sole: z up (sole normal), x forward.
//   Actuated joints may not lie on the chain from the root to either foot (double support keeps
//   both feet planted), so W is fixed relative to the root while the policy acts.
// - Collision pairs exclude parent-child links and the config's ignore_pairs; the pairs whose two
//   links move relative to each other under the actuated joints are `dynamic_collision_pairs`.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <bitset>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "common/status.h"

namespace poise {

inline constexpr int kMaxActuated = 64;
using ActuatedMask = std::bitset<kMaxActuated>;

enum class JointType { kFixed, kRevolute, kContinuous, kPrismatic };

// Rigid transform; cheaper to compose than Eigen::Isometry3d's 4x4 product.
struct Pose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Pose operator*(const Pose& o) const { return {R * o.R, R * o.p + p}; }
  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return R * x + p; }
  Pose inverse() const { return {R.transpose(), -(R.transpose() * p)}; }
};

struct Link {
  std::string name;
  int parent = -1;               // index of the parent link, -1 for the root
  std::string joint_name;        // URDF joint connecting this link to its parent ("" for the root)
  JointType joint_type = JointType::kFixed;
  int q_index = -1;              // entry of the full configuration, -1 for fixed joints and the root
  Pose X_parent_joint;           // joint frame in the parent link frame (URDF <origin>)
  Eigen::Vector3d axis_J = Eigen::Vector3d::UnitZ();  // joint axis in the joint frame, unit
  double mass = 0.0;             // kg
  Eigen::Vector3d com_L = Eigen::Vector3d::Zero();    // centre of mass in the link frame
  Eigen::Matrix3d inertia_L = Eigen::Matrix3d::Zero();  // about the CoM, axes of the link frame
  ActuatedMask moved_by;         // actuated joints (by action index) that move this link in W
};

struct JointInfo {
  std::string name;
  int link = -1;                 // child link of the joint
  double lower = 0.0, upper = 0.0;  // rad (or m), after config overrides
  double velocity_limit = 0.0;   // from URDF, 0 if absent
  std::string mimic_of;          // the URDF <mimic joint=...>, "" if none (a follower, not a motor)
};

struct EndEffector {
  std::string name;              // "right", "left", ...
  int link = -1;
  Eigen::Vector3d p_L_tip = Eigen::Vector3d::Zero();
};

struct Foot {
  std::string name;
  int link = -1;
  Pose X_L_sole;                 // sole frame (centre, x forward, z up) in the foot link frame
  double length = 0.0, width = 0.0;  // sole rectangle, m
};

struct Capsule {
  int link = -1;
  Eigen::Vector3d a_L, b_L;      // segment end points in the link frame
  double radius = 0.0;
};

struct RobotModel {
  std::string name;
  std::string config_path, urdf_path;
  std::vector<Link> links;
  std::vector<JointInfo> joints;       // movable joints, indexed by q index
  std::vector<int> actuated;           // q indices, in action order
  Eigen::VectorXd q_nominal;           // full configuration: stance for the fixed joints, nominal pose for the actuated
  std::vector<EndEffector> end_effectors;
  std::vector<Foot> feet;              // feet[0] is the base foot
  std::vector<Capsule> capsules;
  std::vector<std::pair<int, int>> collision_pairs;          // capsule index pairs that are checked
  std::vector<std::pair<int, int>> dynamic_collision_pairs;  // subset that the actuated joints can change
  double total_mass = 0.0;
  // What the robot is (every parsed value that shapes kinematics, dynamics, the action and the
  // checks; not comments, formatting, the name or paths): policies and wire messages carry it.
  // Printed everywhere as fingerprintHex(): 0x and 16 hex digits.
  uint64_t fingerprint = 0;
  uint64_t legacy_fingerprint = 0;     // FNV-1a of the config and URDF text (older policies carry it)

  int dof() const { return static_cast<int>(joints.size()); }
  int numActuated() const { return static_cast<int>(actuated.size()); }
  int findLink(const std::string& n) const;
  int findJoint(const std::string& n) const;          // q index or -1
  int findEndEffector(const std::string& n) const;    // index or -1
  // Full configuration with the actuated entries replaced by q_act (size numActuated()).
  Eigen::VectorXd fullConfiguration(const Eigen::VectorXd& q_act) const;
  Eigen::VectorXd actuatedConfiguration(const Eigen::VectorXd& q_full) const;
  Eigen::VectorXd actuatedLower() const;
  Eigen::VectorXd actuatedUpper() const;
};

using RobotModelPtr = std::shared_ptr<const RobotModel>;

// "0x" and 16 hex digits: how every program prints a fingerprint.
std::string fingerprintHex(uint64_t fingerprint);

// Loads the robot config YAML and the URDF it names (relative paths resolve against the YAML's
// folder). Every error names the file and the field.
struct RobotLoadOptions {
  // Keep capsule pairs that overlap at the stance and that no actuated joint moves apart (normally
  // an error naming the first such pair): `poise robot check` loads this way to report them all.
  bool allow_static_overlaps = false;
};
Result<RobotModelPtr> loadRobotModel(const std::string& config_path, const RobotLoadOptions& options = {});

// The models folder: $POISE_MODELS_DIR when set; else PREFIX/share/poise/models when this executable
// is PREFIX/bin/NAME and that folder holds poise_humanoid.yaml (an installed or copied tree); else
// the source tree's models/ compiled in. defaultRobotConfigPath() is its poise_humanoid.yaml.
std::string defaultRobotConfigPath();
std::string modelsDir();

}  // namespace poise
