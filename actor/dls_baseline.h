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

#include "common/environment.h"

namespace poise {

struct DlsBaselineConfig {
  double speed = 0.5;  // largest joint step as a fraction of the action bound (picked on the selection trials, seed 20240)
  int ramp_steps = 20; // steps over which the cap rises linearly from rest
  Status validate() const;
};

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
