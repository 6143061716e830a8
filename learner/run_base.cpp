#include "learner/run_base.h"

#include <algorithm>
#include <cstdio>

namespace poise {

DlsBaselineConfig runBaseConfig(const LearnerConfig& learner) {
  if (learner.residual == "dls")
    return dlsBaseConfigFor("dls-guarded", learner.residual_speed, learner.residual_ramp_steps, learner.residual_limit_gain,
                            learner.residual_ramp_on == "sum");
  const DlsBaselineConfig defaults;
  return dlsBaseConfigFor("dls-guarded", defaults.speed, defaults.ramp_steps, 0.75, true);
}

std::string BaseComparison::verdict() const {
  char b[512];
  if (beats_base())
    std::snprintf(b, sizeof b, "the run's best policy beats its classical base: %.1f%% against %.1f%% at %.0f cm on the run's evaluation trials",
                  100 * best_success, 100 * base_success, 100 * tolerance);
  else
    std::snprintf(b, sizeof b,
                  "the run's best policy does NOT beat its classical base: %.1f%% against %.1f%% at %.0f cm on the run's evaluation "
                  "trials; keep the base (poise eval --baseline dls-guarded) or train longer",
                  100 * best_success, 100 * base_success, 100 * tolerance);
  return b;
}

Result<BaseComparison> compareWithBase(RobotModelPtr model, const EnvConfig& env, const EvalOptions& options, const LearnerConfig& learner,
                                       double tolerance, double best_success) {
  const DlsBaselineConfig config = runBaseConfig(learner);
  auto report = evaluateBaseline(DlsBaseline(config), std::move(model), env, options);
  if (!report.ok()) return report.status().withContext("classical base");
  const auto at = std::find(report->tolerances.begin(), report->tolerances.end(), tolerance);
  if (at == report->tolerances.end()) return invalidArgument("train.best_tolerance: not one of the evaluation's tolerances");
  BaseComparison c;
  char name[160];
  std::snprintf(name, sizeof name, "dls-guarded (speed %.2g, ramp %d, limit gain %.2g, ramp on %s)", config.speed, config.ramp_steps,
                config.limit_gain, config.ramp_on_sum ? "sum" : "hand");
  c.base = name;
  c.tolerance = tolerance;
  c.base_success = report->success_rate[static_cast<size_t>(at - report->tolerances.begin())];
  c.best_success = best_success;
  return c;
}

}  // namespace poise
