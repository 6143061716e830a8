// Zero-moment point, paper Eq. (3):
//   zmp_x = (M g x - dL_y/dt) / (M g + dP_z/dt),  zmp_y = (M g y + dL_x/dt) / (M g + dP_z/dt)
// with (x, y) the CoM, P the linear and L the angular momentum about the origin of W.
//
// ZmpEstimator computes the momentum rates by finite differences over a configuration trajectory
// sampled every control period dt: link velocities from consecutive poses, momenta from those,
// rates from consecutive momenta. Contract: reset() once at the start of a trajectory (the robot at
// rest there), then update() after each forwardKinematics() of the next configuration. Only links
// moved by actuated joints contribute (the stance is fixed in double support). One estimator per
// trajectory; not thread-safe.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "common/kinematics.h"

namespace poise {

inline constexpr double kGravity = 9.81;  // m/s^2

// Eq. (3) from the CoM and the momentum rates.
Eigen::Vector2d zmpFromMomentumRates(double mass, const Eigen::Vector3d& com_W, const Eigen::Vector3d& dP_W,
                                     const Eigen::Vector3d& dL_W);

// A robot at rest: the ZMP is the CoM's ground projection.
inline Eigen::Vector2d staticZmp(const KinematicsData& data) { return data.com_W.head<2>(); }

class ZmpEstimator {
 public:
  explicit ZmpEstimator(const RobotModel& model);
  void reset(const RobotModel& model, const KinematicsData& data);
  // Returns zmp_W for the configuration in `data`, dt seconds after the previous one.
  Eigen::Vector2d update(const RobotModel& model, const KinematicsData& data, double dt);
  const Eigen::Vector3d& linearMomentumRate() const { return dP_W_; }
  const Eigen::Vector3d& angularMomentumRate() const { return dL_W_; }

 private:
  std::vector<int> moving_links_;
  std::vector<Eigen::Vector3d> prev_p_W_linkcom_;
  std::vector<Eigen::Matrix3d> prev_R_W_link_;
  Eigen::Vector3d prev_P_W_ = Eigen::Vector3d::Zero(), prev_L_W_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d dP_W_ = Eigen::Vector3d::Zero(), dL_W_ = Eigen::Vector3d::Zero();
};

}  // namespace poise
