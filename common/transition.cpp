#include "common/transition.h"

namespace poise {

Status ReplayDims::validate() const {
  if (state <= 0) return invalidArgument("replay.dims.state: must be > 0");
  if (action <= 0) return invalidArgument("replay.dims.action: must be > 0");
  if (goal < 0) return invalidArgument("replay.dims.goal: must be >= 0");
  return Status::Ok();
}

void SampleBatch::clear() {
  size = 0;
  for (auto* v : {&state, &action, &reward, &next_state, &terminal, &weight, &hindsight_goal}) v->clear();
  key.clear();
  policy_version.clear();
  relabeled.clear();
  safe.clear();
}

}  // namespace poise
