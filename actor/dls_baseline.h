// DlsBaseline: a classical, non-learned controller for the reaching task, the yardstick the
// learned policy is measured against (`poise eval --baseline dls`, docs/presets.md).
//
// Each step moves the joints along the guarded layout's limit-weighted damped least-squares step
// (ReachEnv, common/environment.h) scaled to the whole error, J^+ (goal - hand): one step would
// close the error if J were constant. That step is capped so no joint moves more than
//   min(speed * action_bound, last + speed * action_bound / ramp_steps),  last = max_i |q_i - q_prev_i|:
// from rest the cap rises by speed * action_bound / ramp_steps per step, which keeps the
// acceleration (the dynamic ZMP's swing) small, and the speed cap keeps the motion slow enough to
// stay balanced. Plain, it knows nothing of the ZMP or of collisions: what an engineer would
// write first, not a solution.
// With `balance` the capped step also adds the state's dq_balance, the
// null-space step that moves the CoM back inside the support polygon, and is capped again:
// `poise eval --baseline dls-balanced`, the stronger yardstick.
// With `limit_gain` > 0 it also adds a joint-limit avoidance step in the hand task's null space,
//   dq_limits = limit_gain * action_bound * (I - J^T (J J^T + (1 cm)^2 I)^-1 J) (room_up - room_down),
// which backs joints off limits they are within 0.2 rad of (room < 1) without moving the hand (to
// first order), and is capped again. Why: the greedy step's main remaining failure is a stall in
// front of a reachable goal with the arm stretched (elbow at its straight limit, shoulder at its
// own): the error then lies along J's weakest direction and no joint step the limits allow closes
// it (docs/research/15_guarded_yardstick.md, finding 11). Backing off the limits keeps the arm out of that corner.
// With `ramp_on_sum` the speed and ramp cap is applied once, to the sum of the uncapped hand step
// (capped at the top speed only) and the null-space terms, instead of to the hand step before they
// are added. Why: the CoM step and the hand step can point against each other in joint space
// (both move the CoM, one out, one back), so their sum is smaller than either; the ramp then reads
// that small last step, lowers the hand step's cap, and the two settle into a stall with the hand
// 21 cm short and every step safe (held-out trial 64: 0.2 mm per step after 20 steps). Capping the
// sum keeps the hand step at full size inside it, and the ramp still bounds the executed step's
// growth. Measured on the selection trials it adds 1 point (95.3 to 96.3% at 1 cm on the guarded
// yardstick), held out 2 (93.3 to 95.3%), on Poppy 5 (docs/research/19_summed_ramp.md, finding 15).
// With `avoid` (which needs `balance`) the step is last projected
// onto the state's collision velocity damper, g_collision . a >= lo_collision (the least change
// that satisfies it), and capped again: the hand step keeps its part along the torso's surface
// instead of pressing into it, where the shield could only hold. `poise eval --baseline dls-guarded`.
// The action is a function of the state alone (the ramp reads the last step from it), so a
// policy can carry it as its base: a residual policy outputs base + network (actor/policy.h).
//
// Contract: act() needs an environment with the guarded layout (it reads the terms from the
// state); it is const and thread-safe. Deterministic.
// dlsBaseAction() is the same action from a raw state (float for the learner's batches, double
// for the Eigen policy).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <string>

#include "common/environment.h"

namespace poise {

struct DlsBaselineConfig {
  double speed = 0.5;  // largest joint step as a fraction of the action bound (picked on the selection trials, seed 20240)
  int ramp_steps = 20; // steps over which the cap rises linearly from rest
  bool balance = false; // add the guarded layout's CoM step
  double limit_gain = 0.0;  // null-space joint-limit avoidance, fraction of the action bound (0 = off)
  bool avoid = false;       // the guarded layout's collision damper (needs balance)
  bool ramp_on_sum = false; // cap the summed step once (true) or the hand step first (false, the original yardstick)
  static constexpr const char* kLayout = "guarded";  // the env layout every variant reads
  Status validate() const;
};

// Whether a state layout carries the base's terms (only the guarded layout does).
inline bool dlsBaseReadsLayout(const std::string& layout) { return layout == DlsBaselineConfig::kLayout; }

// The base of a named controller: "dls" (the hand step alone), "dls-balanced" (with the CoM step)
// or "dls-guarded" (also the collision damper; the residual policies' base). The one mapping the
// yardstick's CLI, the residual policy and the learner share. Unknown names give dls-guarded's
// terms; callers validate the name first (isDlsController).
inline bool isDlsController(const std::string& name) { return name == "dls" || name == "dls-balanced" || name == "dls-guarded"; }
inline DlsBaselineConfig dlsBaseConfigFor(const std::string& controller, double speed, int ramp_steps, double limit_gain,
                                          bool ramp_on_sum) {
  DlsBaselineConfig c;
  c.ramp_on_sum = ramp_on_sum;
  c.speed = speed;
  c.ramp_steps = ramp_steps;
  c.avoid = controller != "dls" && controller != "dls-balanced";
  c.balance = controller != "dls";
  c.limit_gain = limit_gain;
  return c;
}

// The shipped yardstick (the README's classical base: dls-guarded, limit gain 0.75, the ramp on
// the summed step), the base a plain actor is compared with.
inline DlsBaselineConfig shippedYardstickConfig() {
  const DlsBaselineConfig defaults;
  return dlsBaseConfigFor("dls-guarded", defaults.speed, defaults.ramp_steps, 0.75, true);
}

// The ramped cap the state allows, min(speed * action_bound, last + speed * action_bound / ramp_steps)
// with last = max_i |q_i - q_prev_i| read from the state (speed * action_bound without a ramp).
// A residual policy may clip its summed action to it (PolicyMeta::residual_clip_to_ramp).
template <typename T>
double dlsRampCap(const T* state, int n, double action_bound, const DlsBaselineConfig& config) {
  const T* dq_last = state + 2 * n + 13;  // q - q_prev
  double last = 0.0;
  for (int i = 0; i < n; ++i) last = std::max(last, std::abs(double(dq_last[i])));
  const double top = config.speed * action_bound;
  return config.ramp_steps > 0 ? std::min(top, last + top / config.ramp_steps) : top;
}

// The baseline's action from a guarded state of n actuated joints (13n + 18 values), action n: the
// one definition the baseline, the Eigen policy and the learner share.
template <typename T>
void dlsBaseAction(const T* state, int n, double action_bound, const DlsBaselineConfig& config, T* action) {
  // The guidance step solves for u = e / (|e| + scale); the same system solved for e is that step
  // times |e| + scale.
  const T* e = state + n + 7;  // goal - hand
  const double distance = std::sqrt(double(e[0]) * e[0] + double(e[1]) * e[1] + double(e[2]) * e[2]);
  const T* dq_dls = state + ReachEnv::guidedStepOffset(n);
  double largest = 0.0;
  for (int i = 0; i < n; ++i) {
    action[i] = static_cast<T>(dq_dls[i] * (distance + ReachEnv::kPrecisionScale));
    largest = std::max(largest, std::abs(double(action[i])));
  }
  const double top = config.speed * action_bound;
  const double ramp_cap = dlsRampCap(state, n, action_bound, config);
  const double cap = config.ramp_on_sum ? top : ramp_cap;  // for the parts; the sum gets ramp_cap below
  auto capTo = [&](double largest_now) {
    if (largest_now <= cap) return;
    const double shrink = cap / largest_now;
    for (int i = 0; i < n; ++i) action[i] = static_cast<T>(action[i] * shrink);
  };
  capTo(largest);
  // Each null-space term is added after the cap so the hand step cannot drown it, then capped together.
  if (config.balance) {
    const T* dq_balance = state + ReachEnv::balanceStepOffset(n);
    largest = 0.0;
    for (int i = 0; i < n; ++i) {
      action[i] = static_cast<T>(action[i] + dq_balance[i]);
      largest = std::max(largest, std::abs(double(action[i])));
    }
    capTo(largest);
  }
  if (config.limit_gain > 0.0) {
    const T* J = state + 4 * n + 13;  // row-major 3 x n
    const T* room_up = state + 8 * n + 17;
    const T* room_down = state + 9 * n + 17;
    // y = (J J^T + damping^2 I)^-1 J z, then z - J^T y: z projected into the hand task's null space.
    Eigen::Matrix3d A = ReachEnv::kBalanceDamping * ReachEnv::kBalanceDamping * Eigen::Matrix3d::Identity();
    Eigen::Vector3d Jz = Eigen::Vector3d::Zero();
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d j(J[i], J[n + i], J[2 * n + i]);
      A.noalias() += j * j.transpose();
      Jz += j * (double(room_up[i]) - double(room_down[i]));
    }
    const Eigen::Vector3d y = A.llt().solve(Jz);
    const double gain = config.limit_gain * action_bound;
    largest = 0.0;
    for (int i = 0; i < n; ++i) {
      const double z = double(room_up[i]) - double(room_down[i]);
      const double jty = double(J[i]) * y[0] + double(J[n + i]) * y[1] + double(J[2 * n + i]) * y[2];
      action[i] = static_cast<T>(action[i] + gain * (z - jty));
      largest = std::max(largest, std::abs(double(action[i])));
    }
    capTo(largest);
  }
  if (config.avoid) {
    const T* g = state + ReachEnv::collisionOffset(n);
    double ga = 0.0, gg = 0.0;
    for (int i = 0; i < n; ++i) {
      ga += double(g[i]) * action[i];
      gg += double(g[i]) * g[i];
    }
    const double missing = double(g[n]) - ga;  // lo_collision - g . a
    if (missing > 0.0 && gg > 1e-12) {
      largest = 0.0;
      for (int i = 0; i < n; ++i) {
        action[i] = static_cast<T>(action[i] + g[i] * (missing / gg));
        largest = std::max(largest, std::abs(double(action[i])));
      }
      // Scaling towards zero keeps g . a >= lo_collision wherever lo_collision <= 0 (above the target).
      capTo(largest);
    }
  }
  if (config.ramp_on_sum) {
    // Last, so the executed step is what the ramp bounds (capping before the damper measured worse:
    // 94.7% held out against 95.3%).
    largest = 0.0;
    for (int i = 0; i < n; ++i) largest = std::max(largest, std::abs(double(action[i])));
    if (largest > ramp_cap)
      for (int i = 0; i < n; ++i) action[i] = static_cast<T>(action[i] * (ramp_cap / largest));
  }
}

class DlsBaseline {
 public:
  explicit DlsBaseline(DlsBaselineConfig config = {});
  // Writes the action for the environment's current state. env.config().state must be "guarded".
  void act(const ReachEnv& env, Eigen::VectorXd& action) const;
  const DlsBaselineConfig& config() const { return config_; }

 private:
  DlsBaselineConfig config_;
};

}  // namespace poise
