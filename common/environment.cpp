#include "common/environment.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

#include "common/self_collision.h"

namespace poise {

void EnvConfig::bind(ConfigBinder& b, const std::string& p) {
  b.bind(p + "hand", &hand);
  b.bind(p + "state", &state);
  b.bind(p + "max_steps", &max_steps);
  b.bind(p + "action_bound", &action_bound);
  b.bind(p + "control_period", &control_period);
  b.bind(p + "alpha", &alpha);
  b.bind(p + "beta", &beta);
  b.bind(p + "motion", &motion);
  b.bind(p + "kappa", &kappa);
  b.bind(p + "zmp_margin_penalty", &zmp_margin_penalty);
  b.bind(p + "zmp_margin_zone", &zmp_margin_zone);
  b.bind(p + "lambda", &lambda);
  b.bind(p + "unsafe_penalty", &unsafe_penalty);
  b.bind(p + "reach_threshold", &reach_threshold);
  b.bind(p + "stability_margin", &stability_margin);
  b.bind(p + "collision_clearance", &collision_clearance);
  b.bind(p + "goal_joint_radius", &goal_joint_radius);
  b.bind(p + "reset_attempts", &reset_attempts);
  b.bind(p + "seed", &seed);
}

Status EnvConfig::validate() const {
  if (state != "paper" && state != "extended" && state != "guarded")
    return invalidArgument("env.state: expected 'paper', 'extended' or 'guarded', got '" + state + "'");
  if (max_steps <= 0) return invalidArgument("env.max_steps: must be > 0");
  if (!(action_bound > 0.0 && action_bound < 1.0)) return invalidArgument("env.action_bound: must be in (0, 1) rad per step");
  if (!(control_period > 0.0)) return invalidArgument("env.control_period: must be > 0");
  if (!(reach_threshold > 0.0)) return invalidArgument("env.reach_threshold: must be > 0");
  if (!(alpha >= 0 && beta >= 0 && kappa >= 0 && lambda >= 0)) return invalidArgument("env.alpha/beta/kappa/lambda: must be >= 0");
  if (!(zmp_margin_penalty >= 0 && std::isfinite(zmp_margin_penalty))) return invalidArgument("env.zmp_margin_penalty: must be >= 0 (0 = off)");
  if (!(zmp_margin_zone > 0 && zmp_margin_zone < 1)) return invalidArgument("env.zmp_margin_zone: must be in (0, 1) m");
  if (zmp_margin_penalty > 0 && state == "paper")
    return invalidArgument("env.zmp_margin_penalty: needs a layout holding the ZMP margin (extended or guarded), got 'paper'");
  if (motion != "start" && motion != "step")
    return invalidArgument("env.motion: expected 'start' (q - q_start) or 'step' (q - q_prev), got '" + motion + "'");
  if (unsafe_penalty != "replace" && unsafe_penalty != "add")
    return invalidArgument("env.unsafe_penalty: expected 'replace' or 'add', got '" + unsafe_penalty + "'");
  if (reset_attempts <= 0) return invalidArgument("env.reset_attempts: must be > 0");
  if (!(goal_joint_radius >= 0.0)) return invalidArgument("env.goal_joint_radius: must be >= 0");
  return Status::Ok();
}

double ReachEnv::rewardOf(const EnvConfig& c, bool safe, double distance, double motion) {
  const double shaped = -c.alpha * (100.0 * distance) - c.beta * motion;
  if (safe) return shaped;
  return c.unsafe_penalty == "add" ? shaped - c.kappa : -c.kappa;
}

ReachEnv::ValueRange ReachEnv::valueRange(const RobotModel& model, const EnvConfig& c, int hand, double gamma) {
  // Chain length from the hand's tip up to its topmost actuated joint: every hand position lies
  // within that radius of that joint, so two of them within twice it.
  const EndEffector& ee = model.end_effectors.at(static_cast<size_t>(hand));
  double length = ee.p_L_tip.norm(), reach = 0.0;
  std::vector<bool> actuated(model.joints.size(), false);
  for (int qi : model.actuated) actuated[static_cast<size_t>(qi)] = true;
  for (int link = ee.link; link >= 0 && model.links[static_cast<size_t>(link)].parent >= 0;
       link = model.links[static_cast<size_t>(link)].parent) {
    const Link& l = model.links[static_cast<size_t>(link)];
    if (l.q_index >= 0 && actuated[static_cast<size_t>(l.q_index)]) reach = length;
    length += l.X_parent_joint.p.norm();
  }
  const double distance_max = 2.0 * reach;
  double motion_max = 0.0;
  if (c.motion == "step") {
    motion_max = std::sqrt(static_cast<double>(model.numActuated())) * c.action_bound;
  } else {
    motion_max = (model.actuatedUpper() - model.actuatedLower()).norm();
  }
  const double shaped_min = rewardOf(c, true, distance_max, motion_max);
  ValueRange v;
  v.step_min = std::min(shaped_min, rewardOf(c, false, distance_max, motion_max)) - std::max(0.0, c.zmp_margin_penalty);
  v.step_max = c.lambda;
  v.q_min = v.step_min / (1.0 - gamma);
  v.q_max = v.step_max;
  return v;
}

double ReachEnv::marginPenaltyOf(const EnvConfig& c, double margin) {
  if (c.zmp_margin_penalty <= 0) return 0.0;
  return c.zmp_margin_penalty * std::clamp((c.zmp_margin_zone - margin) / c.zmp_margin_zone, 0.0, 1.0);
}

int ReachEnv::stateSizeFor(const std::string& layout, int n) {
  if (layout == "paper") return n + 7;
  if (layout == "guarded") return 13 * n + 18;
  return 7 * n + 13;
}

bool ReachEnv::layoutHasGoalTerms(const std::string& layout) {
  return layout == "extended" || layout == "guarded";
}

Status ReachEnv::checkRelabeling(const EnvConfig& c) {
  if (layoutHasGoalTerms(c.state)) return Status::Ok();
  return invalidArgument("replay.her_fraction: hindsight relabeling needs env.state extended or guarded "
                         "(the reward needs goal - hand and the motion term in the state), got '" + c.state + "'");
}

ReachEnv::ReachEnv(RobotModelPtr model, const EnvConfig& config)
    : model_(std::move(model)), config_(config), data_(*model_), zmp_(*model_), rng_(config.seed) {
  POISE_DEMAND(config_.validate().ok());
  hand_ = model_->findEndEffector(config_.hand);
  POISE_DEMAND(hand_ >= 0);
  extended_ = layoutHasGoalTerms(config_.state);
  guarded_ = config_.state == "guarded";
  motion_per_step_ = config_.motion == "step";
  state_size_ = stateSizeFor(config_.state, model_->numActuated());
  state_ = Eigen::VectorXd::Zero(state_size_);
  J_W_hand_ = Eigen::MatrixXd::Zero(3, model_->numActuated());
  lower_ = model_->actuatedLower();
  upper_ = model_->actuatedUpper();
  q_full_ = model_->q_nominal;
  q_ = q_start_ = q_prev_ = model_->actuatedConfiguration(q_full_);
  forwardKinematics(*model_, data_, q_full_);
  // Feet never move in double support, so the polygon is computed once.
  polygon_ = SupportPolygon::fromFeet(*model_, data_);
  for (const Eigen::Vector2d& v : polygon_.vertices()) polygon_centre_W_ += v;
  polygon_centre_W_ /= static_cast<double>(polygon_.vertices().size());
  J_W_com_ = J_W_a_ = J_W_b_ = Eigen::MatrixXd::Zero(3, model_->numActuated());
}

Result<ReachEnv> ReachEnv::create(RobotModelPtr model, const EnvConfig& config) {
  POISE_RETURN_IF_ERROR(config.validate());
  if (model->findEndEffector(config.hand) < 0) return invalidArgument("env.hand: no end effector '" + config.hand + "' in the robot config");
  return ReachEnv(std::move(model), config);
}

void ReachEnv::loadConfiguration(const Eigen::VectorXd& q_act) {
  for (int a = 0; a < model_->numActuated(); ++a) q_full_[model_->actuated[a]] = q_act[a];
  forwardKinematics(*model_, data_, q_full_);
}

bool ReachEnv::isRestingStable(const Eigen::VectorXd& q_act) {
  loadConfiguration(q_act);
  return polygon_.signedDistance(staticZmp(data_)) >= config_.stability_margin &&
         collisionFree(*model_, data_, model_->dynamic_collision_pairs, config_.collision_clearance);
}

Status ReachEnv::sampleRestingConfiguration(Eigen::VectorXd* q_act) {
  Eigen::VectorXd q(model_->numActuated());
  for (int attempt = 0; attempt < config_.reset_attempts; ++attempt) {
    for (int a = 0; a < q.size(); ++a) q[a] = rng_.uniform(lower_[a], upper_[a]);
    if (isRestingStable(q)) {
      *q_act = q;
      return Status::Ok();
    }
  }
  return Status(StatusCode::kFailedPrecondition,
                "no stable, collision-free configuration in " + std::to_string(config_.reset_attempts) + " samples");
}

Status ReachEnv::reset() {
  Eigen::VectorXd q_goal, q_start;
  if (config_.goal_joint_radius > 0.0) {
    POISE_RETURN_IF_ERROR(sampleRestingConfiguration(&q_start));
    const double r = config_.goal_joint_radius;
    bool found = false;
    for (int attempt = 0; attempt < config_.reset_attempts && !found; ++attempt) {
      q_goal = q_start;
      for (int a = 0; a < q_goal.size(); ++a) q_goal[a] = std::clamp(q_start[a] + rng_.uniform(-r, r), lower_[a], upper_[a]);
      found = isRestingStable(q_goal);
    }
    if (!found) return Status(StatusCode::kFailedPrecondition, "no stable goal configuration near the start");
  } else {
    POISE_RETURN_IF_ERROR(sampleRestingConfiguration(&q_goal));
    POISE_RETURN_IF_ERROR(sampleRestingConfiguration(&q_start));
  }
  loadConfiguration(q_goal);
  const Eigen::Vector3d goal = endEffectorPosition(*model_, data_, hand_);
  return resetTo(q_start, goal);
}

Status ReachEnv::resetTo(const Eigen::VectorXd& q_start, const Eigen::Vector3d& p_W_goal) {
  if (q_start.size() != model_->numActuated())
    return invalidArgument("q_start: expected " + std::to_string(model_->numActuated()) + " values, got " + std::to_string(q_start.size()));
  q_ = q_start.cwiseMax(lower_).cwiseMin(upper_);
  q_start_ = q_prev_ = q_;
  p_W_goal_ = p_W_goal;
  steps_ = 0;
  loadConfiguration(q_);
  zmp_.reset(*model_, data_);
  zmp_W_ = staticZmp(data_);
  margin_ = polygon_.signedDistance(zmp_W_);
  computeState(false);
  return Status::Ok();
}

StepResult ReachEnv::step(const Eigen::Ref<const Eigen::VectorXd>& action) {
  POISE_DEMAND(action.size() == model_->numActuated());
  q_prev_ = q_;
  const double b = config_.action_bound;
  // Clip to the bound, integrate, then keep inside the joint limits (NaN actions count as 0).
  for (int a = 0; a < q_.size(); ++a) {
    const double u = std::isfinite(action[a]) ? std::clamp(action[a], -b, b) : 0.0;
    q_[a] = std::clamp(q_[a] + u, lower_[a], upper_[a]);
  }
  loadConfiguration(q_);
  ++steps_;

  StepResult r;
  r.zmp_W = zmp_W_ = zmp_.update(*model_, data_, config_.control_period);
  r.margin = margin_ = polygon_.signedDistance(zmp_W_);
  r.stable = margin_ >= config_.stability_margin;
  if (guarded_) {
    // One pass over the pairs serves both the check and the state's collision terms: with the zone
    // at least the clearance, a pair closer than the clearance is found as (or behind) the nearest.
    nearest_ = nearestCollisionPair(*model_, data_, model_->dynamic_collision_pairs,
                                    std::max(kCollisionZone, config_.collision_clearance + 1e-9));
    nearest_valid_ = true;
    r.collision_free = nearest_.capsule_a < 0 || nearest_.distance >= config_.collision_clearance;
  } else {
    r.collision_free = collisionFree(*model_, data_, model_->dynamic_collision_pairs, config_.collision_clearance);
  }
  r.distance = (endEffectorPosition(*model_, data_, hand_) - p_W_goal_).norm();
  const double motion = motion_per_step_ ? (q_ - q_prev_).norm() : (q_ - q_start_).norm();
  r.reward = rewardOf(config_, r.stable && r.collision_free, r.distance, motion) - marginPenaltyOf(config_, margin_);
  if (r.stable && r.collision_free && r.distance < config_.reach_threshold) {
    r.reward += config_.lambda;
    r.done = true;
  }
  r.truncated = !r.done && steps_ >= config_.max_steps;
  computeState(r.done);
  return r;
}

void ReachEnv::computeState(bool done) {
  const int n = model_->numActuated();
  const Eigen::Vector3d hand = endEffectorPosition(*model_, data_, hand_);
  state_.head(n) = q_;
  state_.segment<3>(n) = hand;
  state_.segment<3>(n + 3) = p_W_goal_;
  state_[n + 6] = done ? 1.0 : 0.0;
  if (!extended_) return;
  state_.segment<3>(n + 7) = p_W_goal_ - hand;
  state_.segment<2>(n + 10) = zmp_W_;
  state_[n + 12] = margin_;
  state_.segment(n + 13, n) = q_ - q_start_;
  state_.segment(2 * n + 13, n) = q_ - q_prev_;
  endEffectorJacobian(*model_, data_, hand_, J_W_hand_);
  state_.segment(3 * n + 13, n) = J_W_hand_.transpose() * (p_W_goal_ - hand);
  for (int r = 0; r < 3; ++r) state_.segment(4 * n + 13 + r * n, n) = J_W_hand_.row(r).transpose();
  if (!guarded_) return;
  writePrecisionTerms(n, state_.data());
  for (int a = 0; a < n; ++a) {
    constexpr double kPerRad = 1.0 / kLimitZone;  // multiplies instead of 26 divisions per step
    state_[8 * n + 17 + a] = std::clamp((upper_[a] - q_[a]) * kPerRad, 0.0, 1.0);
    state_[9 * n + 17 + a] = std::clamp((q_[a] - lower_[a]) * kPerRad, 0.0, 1.0);
  }
  writeGuidanceTerms(n, state_.data());
  writeBalanceTerms();
  writeCollisionTerms();
}

void ReachEnv::writeBalanceTerms() {
  const int n = model_->numActuated();
  Eigen::Map<Eigen::VectorXd> dq(state_.data() + balanceStepOffset(n), n);
  const Eigen::Vector2d c_W = data_.com_W.head<2>();
  const double margin_c = polygon_.signedDistance(c_W);
  const Eigen::Vector2d to_centre = polygon_centre_W_ - c_W;
  if (margin_c >= kBalanceZone || to_centre.norm() < 1e-9) {
    dq.setZero();
    return;
  }
  comJacobian(*model_, data_, J_W_com_);
  const Eigen::Vector2d dc = to_centre.normalized() * (kBalanceGain * (kBalanceZone - margin_c));
  const auto J_c = J_W_com_.topRows<2>();
  const double l2 = kBalanceDamping * kBalanceDamping;
  const Eigen::Matrix2d A_c = J_c * J_c.transpose() + l2 * Eigen::Matrix2d::Identity();
  const Eigen::VectorXd d_c = J_c.transpose() * A_c.llt().solve(dc);
  const Eigen::Matrix3d A_h = J_W_hand_ * J_W_hand_.transpose() + l2 * Eigen::Matrix3d::Identity();
  dq = d_c - J_W_hand_.transpose() * A_h.llt().solve(J_W_hand_ * d_c);
}

void ReachEnv::writeCollisionTerms() {
  const int n = model_->numActuated();
  Eigen::Map<Eigen::VectorXd> g(state_.data() + collisionOffset(n), n);
  double& lo = state_[collisionOffset(n) + n];
  // step() found the nearest pair already; a reset has not.
  const CollisionDistance near =
      nearest_valid_ ? nearest_ : nearestCollisionPair(*model_, data_, model_->dynamic_collision_pairs, kCollisionZone);
  nearest_valid_ = false;
  const Eigen::Vector3d between = near.p_W_a - near.p_W_b;
  if (near.capsule_a < 0 || near.distance >= kCollisionZone || between.norm() < 1e-9) {  // nothing near (or axes crossing)
    g.setZero();
    lo = 0.0;
    return;
  }
  const Eigen::Vector3d u = between.normalized();
  pointJacobian(*model_, data_, model_->capsules[near.capsule_a].link, near.p_W_a, J_W_a_);
  pointJacobian(*model_, data_, model_->capsules[near.capsule_b].link, near.p_W_b, J_W_b_);
  g = (J_W_a_ - J_W_b_).transpose() * u;
  lo = -kCollisionDamper * (near.distance - kCollisionTarget);
}

template <typename T>
void ReachEnv::writePrecisionTerms(int n, T* s) {
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) d2 += static_cast<double>(s[n + 7 + k]) * s[n + 7 + k];
  const double d = std::sqrt(d2);
  const double shrink = 1.0 / (d + kPrecisionScale);
  for (int k = 0; k < 3; ++k) s[7 * n + 13 + k] = static_cast<T>(shrink * s[n + 7 + k]);
  s[7 * n + 16] = static_cast<T>(std::log((d + 1e-3) / kPrecisionScale));
  for (int a = 0; a < n; ++a) s[7 * n + 17 + a] = static_cast<T>(shrink * s[3 * n + 13 + a]);  // J^T u
}

template <typename T>
void ReachEnv::writeGuidanceTerms(int n, T* s) {
  const T* J = s + 4 * n + 13;  // row-major 3 x n
  const T* u = s + 7 * n + 13;
  const T* room_up = s + 8 * n + 17;
  const T* room_down = s + 9 * n + 17;
  T* dq = s + guidedStepOffset(n);
  // y = (J W J^T + damping^2 I)^-1 u (symmetric 3 x 3, accumulated once per joint); dq = W J^T y.
  const Eigen::Vector3d u_d(u[0], u[1], u[2]);
  auto solve = [&](const double* w) {
    const double l2 = kDlsDamping * kDlsDamping;
    double a00 = l2, a01 = 0, a02 = 0, a11 = l2, a12 = 0, a22 = l2;
    for (int a = 0; a < n; ++a) {
      const double j0 = J[a], j1 = J[n + a], j2 = J[2 * n + a], wa = w ? w[a] : 1.0;
      a00 += wa * j0 * j0, a01 += wa * j0 * j1, a02 += wa * j0 * j2;
      a11 += wa * j1 * j1, a12 += wa * j1 * j2, a22 += wa * j2 * j2;
    }
    // Closed-form inverse (adjugate over determinant): A is symmetric positive definite.
    const double c00 = a11 * a22 - a12 * a12, c01 = a02 * a12 - a01 * a22, c02 = a01 * a12 - a02 * a11;
    const double c11 = a00 * a22 - a02 * a02, c12 = a01 * a02 - a00 * a12, c22 = a00 * a11 - a01 * a01;
    const double inv_det = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02);
    return Eigen::Vector3d(inv_det * (c00 * u_d[0] + c01 * u_d[1] + c02 * u_d[2]),
                           inv_det * (c01 * u_d[0] + c11 * u_d[1] + c12 * u_d[2]),
                           inv_det * (c02 * u_d[0] + c12 * u_d[1] + c22 * u_d[2]));
  };
  auto jt = [&](const Eigen::Vector3d& y, int a) { return J[a] * y[0] + J[n + a] * y[1] + J[2 * n + a] * y[2]; };
  auto room = [&](int a, double direction) { return static_cast<double>(direction > 0 ? room_up[a] : room_down[a]); };
  // Pass 1 unweighted; pass 2 weighted by each joint's room in the direction pass 1 moved it. A
  // joint whose pass-2 step reverses is scaled by its room in the new direction, so no joint is
  // pushed on into a limit it has reached.
  POISE_DEMAND(n <= 64);
  double first[64], w[64];
  const Eigen::Vector3d y1 = solve(nullptr);
  for (int a = 0; a < n; ++a) {
    first[a] = jt(y1, a);
    w[a] = room(a, first[a]);
  }
  const Eigen::Vector3d y2 = solve(w);
  for (int a = 0; a < n; ++a) {
    const double v = w[a] * jt(y2, a);
    dq[a] = static_cast<T>((v > 0) != (first[a] > 0) ? v * room(a, v) : v);
  }
}

}  // namespace poise

namespace poise {

void ReachEnv::relabelGoal(const EnvConfig& c, int n, float* s, float* s2, float* reward, float* terminal, const float* goal,
                           bool safe) {
  POISE_DEMAND(layoutHasGoalTerms(c.state));
  double dist2 = 0.0, motion2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    s[n + 3 + k] = s2[n + 3 + k] = goal[k];
    s[n + 7 + k] = goal[k] - s[n + k];  // goal minus hand, before and after the step
    s2[n + 7 + k] = goal[k] - s2[n + k];
    dist2 += static_cast<double>(s2[n + 7 + k]) * s2[n + 7 + k];
  }
  // q - q_start, or q - q_prev for the per-step motion term: both in the state, neither depends on the goal.
  const int motion_at = c.motion == "step" ? 2 * n + 13 : n + 13;
  for (int a = 0; a < n; ++a) motion2 += static_cast<double>(s2[motion_at + a]) * s2[motion_at + a];
  for (float* x : {s, s2})  // J^T (goal - hand), from the Jacobian stored in the same state
    for (int a = 0; a < n; ++a) {
      double v = 0.0;
      for (int r = 0; r < 3; ++r) v += static_cast<double>(x[4 * n + 13 + r * n + a]) * x[n + 7 + r];
      x[3 * n + 13 + a] = static_cast<float>(v);
    }
  // dq_balance and the collision terms do not depend on the goal: they stay.
  if (c.state == "guarded")
    for (float* x : {s, s2}) {
      writePrecisionTerms(n, x);
      writeGuidanceTerms(n, x);
    }
  const double dist = std::sqrt(dist2);
  // The balance term does not depend on the goal: the margin after the step is in next_state.
  double r = rewardOf(c, safe, dist, std::sqrt(motion2)) - marginPenaltyOf(c, s2[n + 12]);
  const bool reached = safe && dist < c.reach_threshold;
  if (reached) r += c.lambda;
  *reward = static_cast<float>(r);
  *terminal = reached ? 1.0f : 0.0f;
  s2[n + 6] = *terminal;
}

}  // namespace poise
