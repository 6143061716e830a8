#include "common/zmp.h"

namespace poise {

Eigen::Vector2d zmpFromMomentumRates(double mass, const Eigen::Vector3d& com_W, const Eigen::Vector3d& dP,
                                     const Eigen::Vector3d& dL) {
  const double denom = mass * kGravity + dP.z();
  return {(mass * kGravity * com_W.x() - dL.y()) / denom, (mass * kGravity * com_W.y() + dL.x()) / denom};
}

ZmpEstimator::ZmpEstimator(const RobotModel& model) {
  for (int i = 0; i < static_cast<int>(model.links.size()); ++i)
    if (model.links[i].moved_by.any() && model.links[i].mass > 0.0) moving_links_.push_back(i);
  prev_p_W_linkcom_.resize(moving_links_.size());
  prev_R_W_link_.resize(moving_links_.size());
}

void ZmpEstimator::reset(const RobotModel&, const KinematicsData& data) {
  for (size_t k = 0; k < moving_links_.size(); ++k) {
    prev_p_W_linkcom_[k] = data.p_W_linkcom[moving_links_[k]];
    prev_R_W_link_[k] = data.X_W_link[moving_links_[k]].R;
  }
  prev_P_W_.setZero();
  prev_L_W_.setZero();
  dP_W_.setZero();
  dL_W_.setZero();
}

Eigen::Vector2d ZmpEstimator::update(const RobotModel& model, const KinematicsData& data, double dt) {
  POISE_DEMAND(dt > 0.0);
  const double inv_dt = 1.0 / dt;
  Eigen::Vector3d P = Eigen::Vector3d::Zero(), L = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < moving_links_.size(); ++k) {
    const Link& l = model.links[moving_links_[k]];
    const Eigen::Vector3d& c = data.p_W_linkcom[moving_links_[k]];
    const Eigen::Matrix3d& R = data.X_W_link[moving_links_[k]].R;
    const Eigen::Vector3d v = (c - prev_p_W_linkcom_[k]) * inv_dt;
    // Angular velocity from the skew part of R * R_prev^T (sin(theta) * axis; exact to 1e-4 at 0.05 rad).
    const Eigen::Matrix3d dR = R * prev_R_W_link_[k].transpose();
    const Eigen::Vector3d w = 0.5 * inv_dt * Eigen::Vector3d(dR(2, 1) - dR(1, 2), dR(0, 2) - dR(2, 0), dR(1, 0) - dR(0, 1));
    P += l.mass * v;
    L += l.mass * c.cross(v) + R * (l.inertia_L * (R.transpose() * w));
    prev_p_W_linkcom_[k] = c;
    prev_R_W_link_[k] = R;
  }
  dP_W_ = (P - prev_P_W_) * inv_dt;
  dL_W_ = (L - prev_L_W_) * inv_dt;
  prev_P_W_ = P;
  prev_L_W_ = L;
  return zmpFromMomentumRates(model.total_mass, data.com_W, dP_W_, dL_W_);
}

}  // namespace poise
