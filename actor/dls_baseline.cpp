#include "actor/dls_baseline.h"

#include <algorithm>

namespace poise {

Status DlsBaselineConfig::validate() const {
  if (!(speed > 0.0 && speed <= 1.0)) return invalidArgument("baseline.speed: must be in (0, 1] (a fraction of the action bound)");
  if (ramp_steps < 0) return invalidArgument("baseline.ramp_steps: must be >= 0");
  return Status::Ok();
}

DlsBaseline::DlsBaseline(DlsBaselineConfig config) : config_(config) { POISE_DEMAND(config_.validate().ok()); }

void DlsBaseline::act(const ReachEnv& env, Eigen::VectorXd& action) const {
  POISE_DEMAND(env.config().state == config_.layout());
  action.resize(env.actionSize());
  dlsBaseAction(env.state().data(), env.actionSize(), env.actionBound(), config_, action.data());
}

}  // namespace poise
