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
  POISE_DEMAND(env.config().state == "guided");
  const int n = env.actionSize();
  const Eigen::VectorXd& s = env.state();
  // The guided step solves for u = e / (|e| + scale); the same system solved for e is that step
  // times |e| + scale.
  const double distance = s.segment<3>(n + 7).norm();
  action = s.segment(ReachEnv::guidedStepOffset(n), n) * (distance + ReachEnv::kPrecisionScale);
  const double ramp = config_.ramp_steps > 0 ? std::min(1.0, (env.steps() + 1.0) / config_.ramp_steps) : 1.0;
  const double cap = config_.speed * env.actionBound() * ramp;
  const double largest = action.cwiseAbs().maxCoeff();
  if (largest > cap) action *= cap / largest;
}

}  // namespace poise
