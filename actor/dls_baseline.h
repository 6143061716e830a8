// DlsBaseline: a classical, non-learned controller for the reaching task, the yardstick the
// learned policy is measured against (`poise eval --baseline dls`, docs/learning.md).
//
// Each step moves the joints along the guided layout's limit-weighted damped least-squares step
// (ReachEnv, common/environment.h) scaled to the whole error, J^+ (goal - hand): one step would
// close the error if J were constant. That step is capped so no joint moves more than
//   speed * action_bound * min(1, (t + 1) / ramp_steps)
// at step t: the ramp keeps the first steps' acceleration (the dynamic ZMP's swing) small, and the
// speed cap keeps the motion slow enough to stay balanced. It knows nothing of the ZMP or of
// collisions; it is what an engineer would write first, not a solution.
//
// Contract: act() needs an environment with the guided layout (it reads the terms from the
// state); it is const and thread-safe. Deterministic.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "common/environment.h"

namespace poise {

struct DlsBaselineConfig {
  double speed = 0.5;  // largest joint step as a fraction of the action bound (picked on the selection trials, seed 20240)
  int ramp_steps = 20; // steps over which the cap rises linearly from rest
  Status validate() const;
};

// The baseline's action from a guided state of n actuated joints (state has 11n + 17 values,
// action n): the one definition the baseline, the Eigen policy and the learner share.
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
  if (largest > cap) {
    const double shrink = cap / largest;
    for (int i = 0; i < n; ++i) action[i] = static_cast<T>(action[i] * shrink);
  }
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
