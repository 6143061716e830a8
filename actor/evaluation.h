// Evaluation, paper Table I: a trial is a random statically stable start and a reachable goal
// (ReachEnv::reset with a fixed seed, so every policy meets the same trials); the policy acts up to
// max_steps (optionally through the safety shield); a trial succeeds at tolerance t when the final hand error is under t AND every step
// was stable AND collision-free. Runs on the Eigen policy; no LibTorch. Thread-compatible: each
// call owns its environment.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "actor/dls_baseline.h"
#include "actor/paired_comparison.h"
#include "actor/policy.h"
#include "common/environment.h"

namespace poise {

struct EvalOptions {
  int trials = 100;
  uint64_t seed = 20240;
  std::vector<double> tolerances = {0.01, 0.02, 0.05};  // m
  bool shield = false;  // filter every action through SafetyShield (actor/safety_shield.h)
};

// One trial's record, for finding out why trials fail (`poise eval --trials-csv FILE`).
struct TrialRecord {
  double start_error = 0.0, final_error = 0.0, min_error = 0.0;  // hand-goal distance, m
  int steps = 0, unstable_steps = 0, colliding_steps = 0;
  int first_unsafe_step = -1;  // 1-based; -1 when every step was stable and collision-free
  int joints_at_limit = 0;     // at the end, actuated joints within 0.01 rad of a limit
  double return_sum = 0.0;     // undiscounted sum of the environment's rewards (Eq. 4) over the trial's steps
};

struct EvalReport {
  int trials = 0;
  std::vector<double> tolerances, success_rate;  // success_rate[i] at tolerances[i]
  double mean_final_error = 0.0, median_final_error = 0.0;  // m
  double stable_fraction = 0.0;          // over all steps of all trials
  double collision_free_fraction = 0.0;  // over all steps of all trials
  double successful_stable_fraction = 1.0;  // over the steps of successful trials (1 by the definition of success)
  double near_goal_stable_fraction = 1.0;   // over the steps of trials ending within the largest tolerance, safe or not
  double mean_steps = 0.0;
  // Mean undiscounted return per trial, the quantity training maximises (discounted). Trials stop
  // at the smallest tolerance, as training episodes stop at env.reach_threshold (both 1 cm by default).
  double mean_return = 0.0;
  double unsafe_trial_fraction = 0.0;    // trials with at least one unstable or colliding step
  bool shield = false;
  double shield_intervention_fraction = 0.0;  // steps whose action the shield scaled down or held
  std::vector<TrialRecord> per_trial;  // in trial order
};

// Trial success as success_rate counts it: every step stable and collision-free, the final error
// under the tolerance.
inline bool trialSucceeded(const TrialRecord& t, double tolerance) { return t.first_unsafe_step < 0 && t.final_error < tolerance; }

// Two evaluations of the same trials (same options), compared trial by trial at a tolerance.
inline PairedComparison compareReports(const EvalReport& a, const EvalReport& b, double tolerance) {
  std::vector<bool> sa, sb;
  for (const TrialRecord& t : a.per_trial) sa.push_back(trialSucceeded(t, tolerance));
  for (const TrialRecord& t : b.per_trial) sb.push_back(trialSucceeded(t, tolerance));
  return comparePaired(sa, sb);
}

// The environment the policy was trained for: its layout and hand from the policy's metadata, the
// rest from `env`. Episodes stop early once the error is under the smallest tolerance.
Result<EvalReport> evaluatePolicy(const Policy& policy, RobotModelPtr model, EnvConfig env, const EvalOptions& options);

// One episode of a policy from q_start (actuated, at rest) towards p_W_goal, stepped as a trial is
// (through the shield when `shield`), until the error is under `tolerance` or env.max_steps; every
// configuration recorded, for drawing it (`poise eval --goal`, `poise report`).
struct EpisodeRecord {
  std::vector<Eigen::VectorXd> q;         // actuated, action order; the start first, then one per step
  std::vector<Eigen::Vector3d> hand_W;    // hand position per entry
  std::vector<Eigen::Vector2d> zmp_W;     // dynamic ZMP per entry (the start's is static: the CoM)
  std::vector<double> margin;             // signed ZMP distance to the support polygon edge (m)
  std::vector<bool> safe;                 // stable and collision-free (the start: true)
  int first_unsafe_step = -1;             // as in TrialRecord
  double final_error = 0.0;               // m
  bool reached = false;                   // final error under the tolerance and every step safe
};
Result<EpisodeRecord> rolloutPolicy(const Policy& policy, RobotModelPtr model, EnvConfig env, const Eigen::VectorXd& q_start,
                                    const Eigen::Vector3d& p_W_goal, double tolerance, bool shield);

// The same trials for the classical baseline (actor/dls_baseline.h), in the guarded layout.
Result<EvalReport> evaluateBaseline(const DlsBaseline& baseline, RobotModelPtr model, EnvConfig env, const EvalOptions& options);

// The measure itself, for any controller that writes an action for the environment's state.
using Controller = std::function<void(const ReachEnv& env, Eigen::VectorXd& action)>;
Result<EvalReport> evaluateController(const Controller& controller, RobotModelPtr model, EnvConfig env,
                                      const EvalOptions& options);

}  // namespace poise
