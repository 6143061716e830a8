#include "actor/dls_baseline.h"

#include <algorithm>

namespace poise {

Status DlsBaselineConfig::validate() const {
  if (!(speed > 0.0 && speed <= 1.0)) return invalidArgument("baseline.speed: must be in (0, 1] (a fraction of the action bound)");
  if (ramp_steps < 0) return invalidArgument("baseline.ramp_steps: must be >= 0");
  if (avoid && !balance) return invalidArgument("baseline.avoid: needs balance (the guarded layout carries both)");
  if (!(limit_gain >= 0.0 && limit_gain <= 2.0)) return invalidArgument("baseline.limit_gain: must be in [0, 2] (a fraction of the action bound)");
  return Status::Ok();
}

DlsBaseline::DlsBaseline(DlsBaselineConfig config) : config_(config) { POISE_DEMAND(config_.validate().ok()); }

void DlsBaseline::act(const ReachEnv& env, Eigen::VectorXd& action) const {
  POISE_DEMAND(env.config().state == DlsBaselineConfig::kLayout);
  action.resize(env.actionSize());
  dlsBaseAction(env.state().data(), env.actionSize(), env.actionBound(), config_, action.data());
}

}  // namespace poise
