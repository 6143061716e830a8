// RunBase: the classical controller a training run starts from, scored on the run's own
// evaluation trials, so a run never hands over something worse than it without saying so.
//
// Contract:
// - runBaseConfig(): a residual actor's own base (dls-guarded with its speed, ramp, limit gain
//   and ramp placement); for a plain actor, the shipped yardstick (dls-guarded, limit gain 0.75,
//   the ramp on the summed step: the fast preset's base).
// - compareWithBase() evaluates that base and the run's best policy on `options` (the run's
//   train.eval_trials, eval_seed and eval_shield: the trials its best policy was picked on) and
//   compares them trial by trial at `tolerance` (train.best_tolerance; actor/paired_comparison.h).
//   Deterministic; a few seconds for a few hundred trials.
// - verdict(): one line for people, naming both rates, the paired difference and its 95%
//   interval: "beats" only when the interval excludes no difference in the policy's favour,
//   "is worse than" when it excludes it the other way, else "is level with"; what to do when the
//   base is as good or better.
#pragma once

#include <string>

#include "actor/dls_baseline.h"
#include "actor/evaluation.h"
#include "actor/paired_comparison.h"
#include "actor/policy.h"
#include "learner/learner_config.h"

namespace poise {

DlsBaselineConfig runBaseConfig(const LearnerConfig& learner);

struct BaseComparison {
  std::string base;             // e.g. "dls-guarded (speed 0.5, ramp 20, limit gain 0.75, ramp on sum)"
  double tolerance = 0.01;
  double base_success = 0.0;    // at tolerance, on the run's evaluation trials
  double best_success = 0.0;    // the run's best evaluated policy, same trials
  PairedComparison paired;      // best (a) against base (b), trial by trial
  bool beats_base() const { return paired.aBetter(); }
  bool worse_than_base() const { return paired.bBetter(); }
  std::string verdict() const;
};

Result<BaseComparison> compareWithBase(RobotModelPtr model, const EnvConfig& env, const EvalOptions& options,
                                       const LearnerConfig& learner, double tolerance, const Policy& best);

}  // namespace poise
