#include "actor/safety_shield.h"

#include <limits>

namespace poise {

SafetyShield::SafetyShield(std::vector<double> scales) : scales_(std::move(scales)) {}

ShieldResult SafetyShield::filter(const ReachEnv& env, Eigen::VectorXd& action) {
  // No safe candidate: the collision-free one with the largest ZMP margin, so that a robot already
  // outside (where holding stays unsafe) moves back towards the polygon rather than freezing.
  double best_scale = 0.0, best_margin = -std::numeric_limits<double>::infinity();
  raw_valid_ = false;
  auto preview = [&](double s) {
    if (scratch_) *scratch_ = env;  // copy-assignment reuses the scratch's buffers
    else scratch_.emplace(env);
    candidate_ = s * action;
    const StepResult r = scratch_->step(candidate_);
    if (r.collision_free && r.margin > best_margin) best_margin = r.margin, best_scale = s;
    const bool safe = r.stable && r.collision_free;
    if (s == 1.0 && !safe) {
      raw_.result = r;
      raw_.next_state = scratch_->state();
      raw_.p_W_hand = scratch_->handPosition();
      raw_valid_ = true;
    }
    return safe;
  };
  for (double s : scales_)
    if (preview(s)) {
      if (s != 1.0) ++interventions_, action *= s;
      return {s, true};
    }
  ++interventions_;
  if (preview(0.0)) {
    action.setZero();
    return {0.0, true};
  }
  action *= best_scale;
  return {best_scale, false};
}

}  // namespace poise
