#include "learner/run_base.h"

#include <algorithm>
#include <cstdio>

namespace poise {

DlsBaselineConfig runBaseConfig(const LearnerConfig& learner) {
  if (learner.residual == "dls")
    return dlsBaseConfigFor("dls-guarded", learner.residual_speed, learner.residual_ramp_steps, learner.residual_limit_gain,
                            learner.residual_ramp_on == "sum");
  return shippedYardstickConfig();
}

std::string BaseComparison::verdict() const {
  char b[640];
  const char* how = beats_base() ? "beats" : worse_than_base() ? "is WORSE than" : "is level with";
  std::snprintf(b, sizeof b,
                "the run's best policy %s its classical base: %.1f%% against %.1f%% at %.0f cm on the run's %d evaluation trials "
                "(paired: %+.1f points, 95%% CI %+.1f to %+.1f; it alone succeeded on %d, the base alone on %d)%s",
                how, 100 * best_success, 100 * base_success, 100 * tolerance, paired.trials, 100 * paired.diff, 100 * paired.ci_low,
                100 * paired.ci_high, paired.only_a, paired.only_b,
                beats_base() ? "" : "; keep the base (poise eval --baseline dls-guarded) or train longer");
  return b;
}

Result<BaseComparison> compareWithBase(RobotModelPtr model, const EnvConfig& env, const EvalOptions& options, const LearnerConfig& learner,
                                       double tolerance, const Policy& best) {
  const DlsBaselineConfig config = runBaseConfig(learner);
  auto report = evaluateBaseline(DlsBaseline(config), model, env, options);
  if (!report.ok()) return report.status().withContext("classical base");
  auto mine = evaluatePolicy(best, model, env, options);
  if (!mine.ok()) return mine.status().withContext("best policy");
  const auto at = std::find(report->tolerances.begin(), report->tolerances.end(), tolerance);
  if (at == report->tolerances.end()) return invalidArgument("train.best_tolerance: not one of the evaluation's tolerances");
  const size_t k = static_cast<size_t>(at - report->tolerances.begin());
  BaseComparison c;
  char name[160];
  std::snprintf(name, sizeof name, "dls-guarded (speed %.2g, ramp %d, limit gain %.2g, ramp on %s)", config.speed, config.ramp_steps,
                config.limit_gain, config.ramp_on_sum ? "sum" : "hand");
  c.base = name;
  c.tolerance = tolerance;
  c.base_success = report->success_rate[k];
  c.best_success = mine->success_rate[k];
  c.paired = compareReports(*mine, *report, tolerance);
  return c;
}

}  // namespace poise
