// DlsBaseline: a classical, non-learned controller for the reaching task, the yardstick the
// learned policy is measured against (`poise eval --baseline dls`, docs/learning.md).
//
// Each step moves the joints along the guided layout's limit-weighted damped least-squares step
// (ReachEnv, common/environment.h) scaled to the whole error, J^+ (goal - hand): one step would
// close the error if J were constant. That step is capped so no joint moves more than
//   min(speed * action_bound, last + speed * action_bound / ramp_steps),  last = max_i |q_i - q_prev_i|:
// from rest the cap rises by speed * action_bound / ramp_steps per step, which keeps the
// acceleration (the dynamic ZMP's swing) small, and the speed cap keeps the motion slow enough to
// stay balanced. Plain, it knows nothing of the ZMP or of collisions: what an engineer would
// write first, not a solution.
// With `balance` (the balanced layout) the capped step also adds the state's dq_balance, the
// null-space step that moves the CoM back inside the support polygon, and is capped again:
// `poise eval --baseline dls-balanced`, the stronger yardstick.
// The action is a function of the state alone (the ramp reads the last step from it), so a
// policy can carry it as its base: a residual policy outputs base + network (actor/policy.h).
//
// Contract: act() needs an environment with the guided layout, or the balanced one with
// `balance` (it reads the terms from the state); it is const and thread-safe. Deterministic.
// dlsBaseAction() is the same action from a raw state (float for the learner's batches, double
// for the Eigen policy).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "common/environment.h"

namespace poise {

struct DlsBaselineConfig {
  double speed = 0.5;  // largest joint step as a fraction of the action bound (picked on the selection trials, seed 20240)
  int ramp_steps = 20; // steps over which the cap rises linearly from rest
  bool balance = false; // add the balanced layout's CoM step (needs env.state: balanced)
  const char* layout() const { return balance ? "balanced" : "guided"; }  // the env layout it reads
  Status validate() const;
};

// The baseline's action from a guided state of n actuated joints (11n + 17 values; 12n + 17, the
// balanced layout, with config.balance), action n: the one definition the baseline, the Eigen
// policy and the learner share.
template <typename T>
void dlsBaseAction(const T* state, int n, double action_bound, const DlsBaselineConfig& config, T* action) {
  // The guided step solves for u = e / (|e| + scale); the same system solved for e is that step
  // times |e| + scale.
  const T* e = state + n + 7;  // goal - hand
  const double distance = std::sqrt(double(e[0]) * e[0] + double(e[1]) * e[1] + double(e[2]) * e[2]);
  const T* dq_dls = state + ReachEnv::guidedStepOffset(n);
  const T* dq_last = state + 2 * n + 13;  // q - q_prev
  double largest = 0.0, last = 0.0;
  for (int i = 0; i < n; ++i) {
    action[i] = static_cast<T>(dq_dls[i] * (distance + ReachEnv::kPrecisionScale));
    largest = std::max(largest, std::abs(double(action[i])));
    last = std::max(last, std::abs(double(dq_last[i])));
  }
  const double top = config.speed * action_bound;
  const double cap = config.ramp_steps > 0 ? std::min(top, last + top / config.ramp_steps) : top;
  auto capTo = [&](double largest_now) {
    if (largest_now <= cap) return;
    const double shrink = cap / largest_now;
    for (int i = 0; i < n; ++i) action[i] = static_cast<T>(action[i] * shrink);
  };
  capTo(largest);
  if (!config.balance) return;
  // Capped first so the hand step cannot drown the balance step, then together.
  const T* dq_balance = state + ReachEnv::balanceStepOffset(n);
  largest = 0.0;
  for (int i = 0; i < n; ++i) {
    action[i] = static_cast<T>(action[i] + dq_balance[i]);
    largest = std::max(largest, std::abs(double(action[i])));
  }
  capTo(largest);
}

class DlsBaseline {
 public:
  explicit DlsBaseline(DlsBaselineConfig config = {});
  // Writes the action for the environment's current state. env.config().state must be "guided".
  void act(const ReachEnv& env, Eigen::VectorXd& action) const;
  const DlsBaselineConfig& config() const { return config_; }

 private:
  DlsBaselineConfig config_;
};

}  // namespace poise
