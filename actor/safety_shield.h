// SafetyShield: a lookahead filter between the policy and the robot (beyond the paper).
//
// The paper's policy is only taught, through the reward, to keep the ZMP inside the support
// polygon; on held-out trials the shipped policy still makes an unsafe step in ~29% of them, most
// often its very first step (a jump from rest whose acceleration swings the dynamic ZMP over the
// edge of a start that is statically near it). The shield previews the step on a copy of the
// environment and accepts it only if it is stable and collision-free AND the robot can still stop
// afterwards: `brake_steps` steps of evenly decreasing velocity, then two holds (the second is the
// first with no deceleration left in the ZMP: the static CoM, where the robot can stay), all safe
// (1 by default: half the velocity, then rest). Otherwise it tries the action scaled by `scales`
// (1/2 down to 1/16 by default) and finally 0 (hold): the first candidate that passes is taken. When none
// passes, it follows the stopping plan checked with the last accepted step, so a robot that
// started at rest and is only ever moved through the shield never makes an unsafe step. Without
// the braking check the shield is myopic: it lets the robot build up speed towards the edge and
// then finds no safe step (33 of 300 held-out trials unsafe against 9 with one braking step; 2 to
// 5 braking steps reject too much and leave 14-16).
//
// Contract: filter() never changes `env`; it writes the filtered action and returns the factor it
// applied (1 = unchanged, 0 = hold or braking); `safe` covers the step and its way to stop. The
// stopping plan is kept between calls and used only if `env` is where the returned action led
// (same configuration and step count); otherwise the shield starts afresh. With no safe candidate
// and no plan (the robot already outside, where holding stays unsafe) it takes the collision-free
// candidate with the largest ZMP margin and reports `safe` false. Measured effect on the shipped
// policy: docs/research/06_safety_shield.md.
// One shield per thread and per episode being acted (it owns a scratch environment and the plan).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "common/environment.h"

namespace poise {

struct ShieldResult {
  double scale = 1.0;    // factor applied to the policy's action (0 when braking)
  bool safe = true;      // the step, and a way to stop after it, were checked stable and collision-free
  bool braking = false;  // no candidate passed: the next step of the last accepted step's stopping plan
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
  // Scales down to 1/16: from a start near the polygon's edge only a creeping first step passes
  // (1/8 and 1/16 added 5 of 300 held-out successes to {1, 1/2, 1/4} on the shipped policy).
  explicit SafetyShield(std::vector<double> scales = {1.0, 0.5, 0.25, 0.125, 0.0625}, int brake_steps = 1);
  ShieldResult filter(const ReachEnv& env, Eigen::VectorXd& action);
  long interventions() const { return interventions_; }  // calls that changed the action
  // The unchanged action's previewed outcome when its step itself was unsafe; null otherwise
  // (also when only its braking failed).
  const ShieldRawOutcome* rawOutcome() const { return raw_valid_ ? &raw_ : nullptr; }

 private:
  std::vector<double> scales_;
  int brake_steps_ = 1;
  std::optional<ReachEnv> scratch_;
  Eigen::VectorXd candidate_, next_q_, plan_q_;
  std::vector<Eigen::VectorXd> plan_, next_plan_;  // stopping plan after the last accepted step; the one being checked
  int plan_steps_ = -1;                            // env.steps() the plan expects
  ShieldRawOutcome raw_;
  bool raw_valid_ = false;
  long interventions_ = 0;
};

}  // namespace poise
