#include "actor/safety_shield.h"

#include <algorithm>
#include <limits>

namespace poise {

SafetyShield::SafetyShield(std::vector<double> scales, int brake_steps) : scales_(std::move(scales)), brake_steps_(brake_steps) {}

ShieldResult SafetyShield::filter(const ReachEnv& env, Eigen::VectorXd& action) {
  // The stopping plan is valid only if the caller executed what the shield returned last time.
  if (!plan_.empty() && (plan_q_.size() != env.q().size() || plan_q_ != env.q() || plan_steps_ != env.steps())) plan_.clear();
  // No safe candidate and no plan: the collision-free one with the largest ZMP margin, so that a
  // robot already outside (where holding stays unsafe) moves back towards the polygon.
  double best_scale = 0.0, best_margin = -std::numeric_limits<double>::infinity();
  raw_valid_ = false;
  auto safe = [](const StepResult& r) { return r.stable && r.collision_free; };
  auto reset = [&] {
    if (scratch_) *scratch_ = env;  // copy-assignment reuses the scratch's buffers
    else scratch_.emplace(env);
  };
  auto preview = [&](double s) {
    reset();
    candidate_ = s * action;
    const StepResult r = scratch_->step(candidate_);
    if (r.collision_free && r.margin > best_margin) best_margin = r.margin, best_scale = s;
    if (s == 1.0 && !safe(r)) {
      raw_.result = r;
      raw_.next_state = scratch_->state();
      raw_.p_W_hand = scratch_->handPosition();
      raw_valid_ = true;
    }
    if (!safe(r)) return false;
    next_q_ = scratch_->q();
    // The step must leave a way to stop: slow down in brake_steps even decrements, then hold
    // twice. The first hold's ZMP still carries the deceleration; only the second is the static
    // CoM, which then stays put (a plan whose rest was checked only while decelerating let one of
    // 300 trials end on the edge, CoM 0.3 mm outside).
    next_plan_.clear();
    for (int h = 1; h <= brake_steps_ + 2; ++h) {
      const int left = std::max(brake_steps_ + 1 - h, 0);
      next_plan_.push_back(candidate_ * (static_cast<double>(left) / (brake_steps_ + 1)));
      if (brake_steps_ > 0 && !safe(scratch_->step(next_plan_.back()))) return false;
    }
    return true;
  };
  auto accept = [&](double s) {
    plan_.assign(next_plan_.begin(), next_plan_.end());
    plan_q_ = next_q_;
    plan_steps_ = env.steps() + 1;
    if (s != 1.0) ++interventions_, action *= s;
    return ShieldResult{s, true, false};
  };
  for (double s : scales_)
    if (preview(s)) return accept(s);
  if (brake_steps_ > 0 && !plan_.empty()) {
    ++interventions_;
    // The last accepted step's stopping plan: checked safe when that step was taken.
    action = plan_.front();
    plan_.erase(plan_.begin());
    reset();
    scratch_->step(action);
    plan_q_ = scratch_->q();
    plan_steps_ = env.steps() + 1;
    return {0.0, true, true};
  }
  if (preview(0.0)) return accept(0.0);
  ++interventions_;
  action *= best_scale;
  return {best_scale, false, false};
}

}  // namespace poise
