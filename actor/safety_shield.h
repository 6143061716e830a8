// SafetyShield: a one-step lookahead filter between the policy and the robot (beyond the paper).
//
// The paper's policy is only taught, through the reward, to keep the ZMP inside the support
// polygon; on held-out trials the shipped policy still makes an unsafe step in ~29% of them, most
// often its very first step (a jump from rest whose acceleration swings the dynamic ZMP over the
// edge of a start that is statically near it). The shield previews the step on a copy of the
// environment and, when it is unstable or colliding, scales the action down by `scales` (1, 1/2,
// 1/4 by default) and finally to 0 (hold the configuration): the first safe candidate is taken.
// Holding is safe whenever the robot was at rest; after motion it decelerates, which is not
// always safe, so the shield lowers the unsafe-step rate without guaranteeing zero.
//
// Contract: filter() never changes `env`; it writes the filtered action and returns the factor it
// applied (1 = unchanged, 0 = hold). With no safe candidate (the robot already outside, where
// holding stays unsafe) it takes the collision-free one with the largest ZMP margin and reports
// `safe` false; the measured effect on the shipped policy is in docs/training_results.md.
// Allocation-free after the first call for a given environment size. One shield per thread (it
// owns a scratch environment).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "common/environment.h"

namespace poise {

struct ShieldResult {
  double scale = 1.0;  // factor applied to the policy's action
  bool safe = true;    // the previewed step is stable and collision-free
};

// What the unchanged action would have done, from the preview: a real simulated transition.
// Training stores it beside the executed one (actor.shield), so the critic learns that the
// proposal was unsafe even though the robot never took it.
struct ShieldRawOutcome {
  StepResult result;
  Eigen::VectorXd next_state;
  Eigen::Vector3d p_W_hand = Eigen::Vector3d::Zero();
};

class SafetyShield {
 public:
  explicit SafetyShield(std::vector<double> scales = {1.0, 0.5, 0.25});
  ShieldResult filter(const ReachEnv& env, Eigen::VectorXd& action);
  long interventions() const { return interventions_; }  // calls that changed the action
  // The unchanged action's previewed outcome when the last filter() changed it; null otherwise.
  const ShieldRawOutcome* rawOutcome() const { return raw_valid_ ? &raw_ : nullptr; }

 private:
  std::vector<double> scales_;
  std::optional<ReachEnv> scratch_;
  Eigen::VectorXd candidate_;
  ShieldRawOutcome raw_;
  bool raw_valid_ = false;
  long interventions_ = 0;
};

}  // namespace poise
