// In-process trainer: paper Algorithm 2 in one process (environment -> replay -> agent), the
// reference against which the distributed service is measured. LibTorch-free header.
//
// Acting uses the Eigen export of the actor, refreshed every `weights_every` updates, as the
// distributed actors do (so policy lag is real here too). Writes into out_dir:
//   config.txt            every config value used
//   episodes.csv          episode, env_steps, updates, return, mean_q, final_error, reached, unsafe_steps, sigma, policy_lag, minutes
//   evals.csv             env_steps, episodes, updates, success_0.01, success_0.02, success_0.05, mean_final_error, stable_fraction,
//                         successful_stable_fraction, minutes, then the critic diagnostics of the interval (learner/critic_diagnostics.h)
//   policy_<steps>.bin    the exported actor at each evaluation (for the Table I mode of `poise eval`)
//   policy.bin            the final exported actor
//   policy_best.bin       the best evaluated actor so far, with best.json (actor/best_policy.h:
//                         success at train.best_tolerance on the evaluation trials)
//   checkpoint.bin        networks, optimizers, counters, RNG state (+ replay.bin); resume with `resume`
// Blocks until done; stops at total_steps, at max_minutes, or when `stop_requested` (polled
// between episodes) says so; each stop ends with an evaluation, a checkpoint and policy.bin, so a
// stopped run resumes where it stopped.
#pragma once

#include <functional>
#include <string>

#include "actor/evaluation.h"
#include "actor/exploration.h"
#include "common/environment.h"
#include "learner/learner_config.h"
#include "learner/run_base.h"
#include "replay/replay_buffer.h"

namespace poise {

struct TrainConfig {
  std::string robot;                // robot config path (default robot when empty)
  std::string preset = "custom";
  EnvConfig env;
  LearnerConfig learner;
  ReplayConfig replay;
  NoiseConfig noise;
  int64_t total_steps = 100000;
  int warmup_steps = 5000;          // uniformly random actions before learning starts
  int updates_per_step = 1;
  int weights_every = 100;          // updates between refreshes of the acting policy
  int eval_every = 25000;           // env steps
  int eval_trials = 100;
  bool eval_shield = false;   // evaluations act through SafetyShield (for policies trained with actor.shield)
  uint64_t eval_seed = 20240;
  double best_tolerance = 0.01;     // m; which success rate picks policy_best.bin (0.01, 0.02 or 0.05)
  int checkpoint_every = 50000;     // env steps
  double max_minutes = 0.0;         // 0 = no limit
  int threads = 1;                  // LibTorch intra-op threads
  std::string out_dir = "runs/train";
  std::string resume;               // checkpoint to continue from
  // out_dir already holds a run (evals.csv, checkpoint.bin, policies...) and resume is empty:
  // refused, unless overwrite, which deletes that run's files first.
  bool overwrite = false;

  void bind(ConfigBinder& b);
  Status validate() const;
};

struct TrainSummary {
  int64_t env_steps = 0, episodes = 0;
  uint64_t updates = 0;
  double minutes = 0.0;
  EvalReport final_eval;
  std::string policy_path, checkpoint_path;
  std::string best_policy_path;    // empty when no evaluation ran
  int64_t best_env_steps = -1;
  double best_success = 0.0;       // at best_tolerance
  BaseComparison base;             // the best against the classical base on the same trials (learner/run_base.h)
  std::string stop_reason;         // "steps", "minutes" or "requested"
};

// Loads a preset YAML (configs/*.yaml) and then `--set key=value` overrides into `config`.
Status loadTrainConfig(const std::string& preset_path, const std::vector<std::string>& overrides, TrainConfig* config);

Result<TrainSummary> runTraining(const TrainConfig& config, const std::function<bool()>& stop_requested = nullptr);

}  // namespace poise
