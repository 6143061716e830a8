// LearnerProcess: the learner of the distributed service. Pulls sampled batches from poise-replay
// over DDS (SampleRequest / SampleReply), runs Agent::update on each, publishes the exported actor
// as PolicyWeights every `publish_every` updates, checkpoints the agent, and reports its stats.
// This header is LibTorch-free (the Agent lives behind a pointer in the .cpp).
//
// Contract:
// - create() validates the config, loads the robot, builds the Agent (dims from the robot and
//   env.state, the same fingerprint as the replay and the actors); it does no DDS or file I/O.
//   start() creates out_dir, joins the DDS domain and starts two threads: learn and stats.
// - learn thread (owns the Agent): keeps `prefetch` (>= 2) SampleRequests in flight, each for
//   learner.batch_size rows with min_size = max(train.warmup_steps, batch_size); waits for replies
//   on a WaitSet with a 100 ms timeout. A reply for another learner_id or an unknown request_id is
//   ignored; a malformed one is counted under rejected (by rejectionReason) and its request is
//   re-sent; an empty reply (replay has too few rows) is counted and its request is re-sent after
//   a 200 ms backoff (the replay holds a request up to its timeout_ms while its rate limiter or
//   warm-up says wait); a request unanswered for request_timeout_ms + 1 s is counted and re-sent.
//   At stop the learner cancels its pending requests (a SampleRequest with batch_size 0). Each
//   valid batch gets one Agent::update. Prioritized replay (replay.sampler: prioritized): the
//   batch's TD errors go back to the replay as a PriorityUpdate keyed by the reply's keys.
// - Env steps: the learner follows the replay's heartbeats (role "replay", its "inserted" count),
//   so evaluations happen at the same env-step marks as in the in-process trainer: every
//   train.eval_every env steps (and at stop) the exported actor runs train.eval_trials trials
//   (actor/evaluation.h, seed train.eval_seed) in the learn thread; a row goes to
//   out_dir/evals.csv (the trainer's columns; episodes is -1: the learner does not see episodes)
//   and the policy to out_dir/policy_<env_steps>.bin, so `poise eval --table` reads service runs;
//   the best of them so far is out_dir/policy_best.bin (actor/best_policy.h, train.best_tolerance),
//   and the stats' "eval" object names its env steps and success.
// - resume: a checkpoint path (--resume) restores networks, optimizers, counters and RNG before
//   start; weights versions continue from its update count; evals.csv is appended to.
// - Every publish_every updates (and once at stop): exportPolicy with version = update count and
//   publishes encodePolicy bytes on the weights topic (transient-local keep-last 1).
// - Every checkpoint_every updates, every checkpoint_every_s seconds (when there were updates) and
//   at stop: Agent::saveCheckpoint to out_dir/checkpoint.bin (atomic: the Agent writes path.tmp
//   and renames); the path is in the stats once written. A killed learner so loses at most
//   checkpoint_every_s of updates (poise train restarts it from the checkpoint).
// - A --resume checkpoint that fails its check is never overwritten: it is moved aside to
//   <path>.bad-<unix_ms> and create() fails naming both files.
// - A write that fails (checkpoint, evals.csv, a policy file) is never silent: "write_error" (the
//   last failure, "" once a later checkpoint succeeds) and "write_failures" in the stats, and
//   writeError() after stop() (poise-learner then exits 1), so the launcher stops the run.
// - done() turns true once max_minutes have passed (0 = never); main then calls stop().
// - stop() is idempotent: stops and joins the threads (the learn thread takes the final
//   checkpoint and publishes the final weights before it exits), waits up to 1 s for the weights'
//   acknowledgements, writes the final stats. The destructor calls it.
// - Stats JSON (every stats_every_s, atomically, to stats_path; also a Heartbeat, role "learner"):
//   {"id", "updates", "updates_per_s", "weights_version", "weights_published", "policy_lag" (weights
//   version minus the mean policy_version of the last batch), "requests_sent", "replies_ok",
//   "replies_empty", "request_timeouts", "rejected": {reason: n}, "checkpoint_path",
//   "checkpoints_written", "critic_loss", "actor_loss", "mean_q", "error", "uptime_s",
//   "policy_lag_median" (over the last 2048 batches), "env_steps" (replay's inserted count),
//   "eval": {"env_steps", "updates", "success_0.01", "success_0.02", "success_0.05",
//   "mean_final_error", "stable_fraction"} (the latest evaluation; absent before the first),
//   "resumed_from", "resumed_updates" (the checkpoint's update count), "priority_updates_sent",
//   "result" (at stop, once there is a best policy: {"policy_path" (policy_best.bin), "env_steps",
//   "tolerance", "success", "base", "base_success", "beats_base", "verdict"}, learner/run_base.h)}.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "actor/best_policy.h"
#include "common/robot_model.h"
#include "common/status.h"
#include "learner/critic_diagnostics.h"
#include "learner/trainer.h"
#include "proto/dds_transport.h"
#include "proto/wire_convert.h"

namespace poise {

class Agent;

struct LearnerProcessConfig {
  uint32_t id = 0;
  uint32_t domain_id = 0;
  dds::NetworkConfig network;  // interface, peers, lease (proto/dds_network.h)
  std::string out_dir = "runs/learner";
  int publish_every = 200;          // updates between weight publications
  int checkpoint_every = 5000;      // updates between checkpoints
  double checkpoint_every_s = 60;   // and at least this often while updating (<= 0: by count only)
  int prefetch = 16;                // sample requests kept in flight (>= 2): 16 keep a 50 ms link busy (bench/bench_latency.sh)
  int request_timeout_ms = 5000;    // re-send a request unanswered this long
  double max_minutes = 0;           // 0 = until stopped
  std::string stats_path;           // empty: no stats file
  double stats_every_s = 1.0;
  std::string resume;               // checkpoint to continue from (empty: fresh networks)

  Status validate() const;
};

class LearnerProcess {
 public:
  static Result<std::unique_ptr<LearnerProcess>> create(TrainConfig train, LearnerProcessConfig config);
  ~LearnerProcess();
  LearnerProcess(const LearnerProcess&) = delete;
  LearnerProcess& operator=(const LearnerProcess&) = delete;

  Status start();
  void stop();
  // The last failed write ("" when none failed, or a later checkpoint succeeded).
  std::string writeError() const;

  bool failed() const { return failed_.load(); }
  bool done() const;
  std::string statsJson() const;
  uint64_t fingerprint() const { return fingerprint_; }

 private:
  LearnerProcess();
  void learnLoop();
  void statsLoop();
  void writeStats();
  void fail(const Status& s);
  Status publishWeights();
  Status checkpoint();
  Status evaluate(uint64_t env_steps);
  void followReplay();

  TrainConfig train_;
  LearnerProcessConfig config_;
  RobotModelPtr model_;
  ReplayDims dims_;
  uint64_t fingerprint_ = 0;
  std::unique_ptr<Agent> agent_;  // learn thread only once started
  PolicyMeta meta_;
  std::string checkpoint_file_;
  std::optional<BestPolicyRecord> best_;  // learn thread only once started

  std::unique_ptr<dds::Participant> participant_;
  std::unique_ptr<dds::Writer> request_writer_, weights_writer_, heartbeat_writer_, priority_writer_;
  std::unique_ptr<dds::Reader> reply_reader_, heartbeat_reader_;
  std::atomic<uint64_t> env_steps_{0};  // the replay's inserted count, from its heartbeats

  std::thread learn_thread_, stats_thread_;
  std::atomic<bool> stopping_{false}, failed_{false}, started_{false}, stopped_{false};
  std::mutex wake_mutex_;
  std::condition_variable wake_;  // the stats thread waits on it (guarded by wake_mutex_)

  mutable std::mutex stats_mutex_;  // guards everything below
  uint64_t updates_ = 0, weights_version_ = 0, weights_published_ = 0, requests_sent_ = 0, replies_ok_ = 0,
           replies_empty_ = 0, request_timeouts_ = 0, checkpoints_written_ = 0, heartbeat_seq_ = 0, priority_updates_sent_ = 0;
  double policy_lag_ = 0, critic_loss_ = 0, actor_loss_ = 0, mean_q_ = 0;
  CriticDiagnostics diagnostics_;
  std::string write_error_;
  uint64_t write_failures_ = 0;
  void recordWrite(const Status& st, const char* what);  // logs and records a failure  // since the last evaluation (evals.csv; "critic" in the stats)
  std::map<std::string, uint64_t> rejected_;
  std::string checkpoint_path_, error_, resumed_from_;
  uint64_t resumed_updates_ = 0;
  std::vector<double> lags_;  // ring of the last kLagWindow batches' policy lag
  size_t lag_next_ = 0;
  std::string eval_json_;     // latest evaluation, JSON object text
  std::string result_json_;   // at stop: the best policy against the classical base (learner/run_base.h)
  static constexpr size_t kLagWindow = 2048;
  std::chrono::steady_clock::time_point started_at_;
  uint64_t rate_updates_ = 0;
  std::chrono::steady_clock::time_point rate_at_;
  double updates_per_s_ = 0;
};

}  // namespace poise
