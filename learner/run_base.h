// RunBase: the classical controller a training run starts from, scored on the run's own
// evaluation trials, so a run never hands over something worse than it without saying so.
//
// Contract:
// - runBaseConfig(): a residual actor's own base (dls-guarded with its speed, ramp, limit gain
//   and ramp placement); for a plain actor, the shipped yardstick (dls-guarded, limit gain 0.75,
//   the ramp on the summed step: the fast preset's base).
// - compareWithBase() evaluates that base on `options` (the run's train.eval_trials, eval_seed and
//   eval_shield: the trials its best policy was picked on) and compares the success rates at
//   `tolerance` (train.best_tolerance). Deterministic; a few seconds for a few hundred trials.
// - verdict(): one line for people, naming both rates and what to do when the base is better.
#pragma once

#include <string>

#include "actor/dls_baseline.h"
#include "actor/evaluation.h"
#include "learner/learner_config.h"

namespace poise {

DlsBaselineConfig runBaseConfig(const LearnerConfig& learner);

struct BaseComparison {
  std::string base;             // e.g. "dls-guarded (speed 0.5, ramp 20, limit gain 0.75, ramp on sum)"
  double tolerance = 0.01;
  double base_success = 0.0;    // at tolerance, on the run's evaluation trials
  double best_success = 0.0;    // the run's best evaluated policy, same trials
  bool beats_base() const { return best_success > base_success; }
  std::string verdict() const;
};

Result<BaseComparison> compareWithBase(RobotModelPtr model, const EnvConfig& env, const EvalOptions& options,
                                       const LearnerConfig& learner, double tolerance, double best_success);

}  // namespace poise
