// ActorProcess: one actor of the distributed service. Steps M ReachEnv instances round-robin in
// one acting thread, acts with the current policy plus decaying Gaussian exploration
// (actor/exploration.h), or with uniformly random actions while it has no policy, and publishes
// the transitions in TransitionBatch messages of `batch` rows on the DDS transitions topic.
//
// Contract:
// - Never waits for a learner. A weights thread takes PolicyWeights (transient-local: a late
//   joiner gets the latest), validates and decodes them (proto/wire_convert.h) and, when the version
//   is newer than the one in use, swaps the shared policy pointer under a mutex held only for the
//   pointer copy; the acting thread picks it up at its next step and never blocks on decoding.
//   Rejected weights are counted under their reason and logged.
// - Every transition is tagged with the policy version that produced it (0 = random actions) and
//   with its episode (numbered per actor across its environments) and step.
// - Exploration noise decays with the env steps of the whole service (the replay's inserted count,
//   carried by FlowControl), so the schedule matches the in-process trainer's whatever the number
//   of actors, and continues on resume; before the first FlowControl message, the actor's own count.
// - Publishing only to its replay: before each batch the acting thread reads the replay's
//   FlowControl topic and holds the batch, and stops acting, until (a) it has heard a FlowControl
//   of its own fingerprint within the last 2 s (a replay of this robot and state layout is there:
//   none, or only foreign ones, means wait; what it waits for is logged every 10 s), (b) that
//   replay admits (admit = 0 is its rate limiter: the learner is behind), and (c) the transitions
//   writer is matched. Waits go in 50 ms slices (flow_waits / flow_wait_s) and never while stopping.
// - Nothing lost (replay/replay_server.h, "Streams"): the actor is the stream (id, incarnation)
//   and keeps each published batch until the replay's FlowControl says it is durable (in a
//   snapshot on disk), at most retain_rows rows (beyond that the oldest go first, counted in
//   retention_dropped_transitions: lost only if the replay then dies before its next snapshot).
//   When its replay's nack count for this stream grows, or a new replay (another instance)
//   appears, it re-sends every kept batch from the replay's expected sequence number before any
//   new one (resent_batches); a write blocks up to dds::kTransitionsMaxBlocking and is retried
//   (write_timeouts) until it goes through or stop() is called.
// - Identity: ids are unique among running actors. start() publishes a heartbeat carrying the
//   actor's origin (host, pid, start time, random bits) and listens claim_window_s for heartbeats
//   of other actors with the same id; if one started earlier (ties: the smaller origin), start()
//   fails naming both and nothing is published. A running actor that hears a later claimant logs
//   it (the claimant stops itself). Seeds derive from (seed, id), so unique ids mean seeds never
//   repeat. With id 0 the id is autoActorId(origin).
// - stop() is idempotent: wakes and joins every thread, re-sends what the replay asked for,
//   publishes the partial last batch, waits
//   up to 2 s for the replay's acknowledgements, writes the final stats. The destructor calls it.
// - Stats JSON (every second, atomically, to stats_path): {"id", "steps", "steps_per_s",
//   "episodes", "published_batches", "published_transitions", "unmatched_batches", "unmatched_transitions",
//   "write_timeouts", "policy_version", "weights_received", "weights_rejected": {reason: n},
//   "sigma", "envs", "flow_waits", "flow_wait_s", "waiting_for" ("" or what holds it), "origin",
//   "started_unix_ms", "incarnation", "retained_batches", "retained_transitions", "resent_batches",
//   "resent_transitions", "retention_dropped_transitions", "foreign_replays"}.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "actor/exploration.h"
#include "actor/policy.h"
#include "actor/safety_shield.h"
#include "common/environment.h"
#include "common/robot_model.h"
#include "proto/dds_transport.h"
#include "proto/wire_convert.h"

namespace poise {

struct ActorConfig {
  uint32_t id = 0;                // 0: automatic, from the origin (always >= 2^31, so it never meets a hand-given id)
  int envs = 1;                   // ReachEnv instances stepped round-robin
  uint32_t domain_id = 0;
  dds::NetworkConfig network;  // interface, peers, lease (proto/dds_network.h)
  int batch = 64;                 // transitions per TransitionBatch
  uint64_t seed = 1;
  std::string policy_path;        // optional initial policy
  std::string stats_path;         // empty: no stats file
  double stats_every_s = 1.0;
  double log_every_s = 0;         // > 0: print steps/s to stderr this often
  double max_steps_per_s = 0;     // > 0: throttle the acting thread (tests, shared machines)
  // Act through SafetyShield (actor/safety_shield.h): the executed action is the filtered one, and
  // when the shield changed it, the unchanged action's previewed outcome (unsafe, penalised) is
  // published too, as a one-step episode of its own (hindsight relabels it with its own goal).
  bool shield = false;
  // Identity: who this actor is, for the duplicate check (empty: host:pid@start_ms#random, made
  // by create()), and how long start() listens for another actor with the same id before acting.
  std::string origin;
  double claim_window_s = 1.5;    // longer than the stats/heartbeat period of a running actor
  // Published batches kept until the replay reports them durable (~0.5-1 KB a row): 65536 rows
  // cover a minute between snapshots at ~1,000 steps/s per actor.
  int retain_rows = 65536;

  Status validate() const;
};

// The automatic id of an actor of this origin: 32 bits of its hash with the top bit set.
uint32_t autoActorId(const std::string& origin);
// host:pid@unix_ms#64 random bits: unique across hosts, containers (pid 1 everywhere) and restarts.
std::string makeActorOrigin();

class ActorProcess {
 public:
  static Result<std::unique_ptr<ActorProcess>> create(RobotModelPtr model, EnvConfig env, NoiseConfig noise, ActorConfig config);
  ~ActorProcess();
  ActorProcess(const ActorProcess&) = delete;
  ActorProcess& operator=(const ActorProcess&) = delete;

  Status start();
  void stop();
  bool failed() const { return failed_.load(); }
  std::string statsJson() const;
  uint64_t fingerprint() const { return fingerprint_; }
  uint32_t id() const { return config_.id; }
  const std::string& origin() const { return config_.origin; }

 private:
  ActorProcess() = default;
  void actLoop();
  void weightsLoop();
  void onWeights(const poise_wire_PolicyWeights& msg);
  Status publishBatch();
  // Writes one batch of this stream, retrying write timeouts until stop() (write_timeouts).
  Status writeBatch(const wire::TransitionRows& rows, uint64_t sequence_number);
  Status resendRequested();   // re-sends kept batches from rewind_to_ when one is pending
  void awaitAdmission();
  void pollFlow(std::chrono::milliseconds wait);  // acting thread (or stop() after the join)
  std::string waitingFor() const;                 // "" when it may publish; acting thread
  double noiseClock() const;  // acting thread only
  void statsLoop();
  void writeStats();
  // The duplicate-id check (start(), then each stats tick). `claiming`: a claimant that started
  // earlier is an error naming both; otherwise later claimants are logged once each.
  Status checkClaims(std::chrono::milliseconds wait, bool claiming);
  std::shared_ptr<const Policy> currentPolicy() const;

  RobotModelPtr model_;
  EnvConfig env_config_;
  ActorConfig config_;
  std::vector<ReachEnv> envs_;
  std::unique_ptr<GaussianExploration> noise_;
  Rng random_actions_{1};
  int state_size_ = 0, action_size_ = 0;
  uint64_t fingerprint_ = 0;

  std::unique_ptr<dds::Participant> participant_;
  std::unique_ptr<dds::Writer> transitions_writer_, heartbeat_writer_;
  std::unique_ptr<dds::Reader> weights_reader_, flow_reader_, heartbeat_reader_;
  int64_t started_unix_ms_ = 0;
  std::map<std::string, bool> claimants_logged_;  // stats thread only
  // Acting thread only (and stop() after the join): what the replay's FlowControl said.
  bool admitted_ = false, heard_replay_ = false;
  uint64_t replay_inserted_ = 0, replay_instance_ = 0;
  uint32_t handled_nacks_ = 0;
  bool rewind_pending_ = false;
  uint64_t rewind_to_ = 0;
  std::chrono::steady_clock::time_point last_flow_at_{};
  struct KeptBatch {
    uint64_t sequence_number;
    wire::TransitionRows rows;
  };
  std::deque<KeptBatch> kept_;  // published, not yet durable, oldest first
  uint64_t kept_rows_ = 0;
  uint64_t incarnation_ = 0;
  std::thread act_thread_, weights_thread_, stats_thread_;
  std::mutex wake_mutex_;
  std::condition_variable wake_;  // the stats thread waits on it (guarded by wake_mutex_)
  std::atomic<bool> stopping_{false}, failed_{false}, started_{false}, stopped_{false};

  mutable std::mutex policy_mutex_;            // guards policy_ (pointer copy only)
  std::shared_ptr<const Policy> policy_;

  // Owned by the acting thread (and by stop() after it joined).
  wire::TransitionRows rows_;
  uint64_t sequence_number_ = 0, episodes_started_ = 0, counterfactuals_ = 0;
  std::vector<uint64_t> env_episode_;

  mutable std::mutex stats_mutex_;             // guards everything below
  std::atomic<uint64_t> steps_{0};              // written by the acting thread only
  uint64_t episodes_ = 0, published_batches_ = 0, published_transitions_ = 0, unmatched_batches_ = 0, unmatched_transitions_ = 0,
           write_timeouts_ = 0, flow_waits_ = 0, counterfactuals_published_ = 0, resent_batches_ = 0, resent_transitions_ = 0,
           retention_dropped_ = 0, retained_batches_ = 0, retained_transitions_ = 0;
  std::string waiting_for_;
  std::map<uint64_t, uint64_t> foreign_replays_;  // fingerprint -> FlowControl messages heard from other robots' replays
  double flow_wait_s_ = 0;                     // finished waits; a wait in progress counts from held_since_
  bool holding_ = false;
  std::chrono::steady_clock::time_point held_since_;
  uint64_t weights_received_ = 0, policy_version_ = 0, heartbeat_seq_ = 0;
  std::map<std::string, uint64_t> weights_rejected_;
  double steps_per_s_ = 0, sigma_ = 0;
  uint64_t steps_at_last_stats_ = 0;
  std::chrono::steady_clock::time_point last_stats_at_;
  std::string error_;
  std::chrono::steady_clock::time_point started_at_;
};

}  // namespace poise
