// ReplayServer: the process-level owner of experience. Subscribes to the DDS transitions topic,
// validates every TransitionBatch (proto/wire_convert.h), inserts the accepted rows into a
// ReplayBuffer, counts what it received and rejected, snapshots the buffer to disk periodically,
// and reports its stats (a JSON file written atomically, and a Heartbeat on the stats topic).
//
// Contract:
// - create() validates the config and builds the buffer (dims from the robot and env.state); it
//   does no DDS or file I/O. start() restores the snapshot when the file exists, joins the DDS
//   domain and starts five threads: receive (WaitSet with a 100 ms timeout), sample (answers
//   SampleRequest messages, WaitSet with a 100 ms timeout), snapshot (every snapshot_every_s, on a
//   condition variable), flow and stats (every stats_every_s).
// - A snapshot that fails its check (checksum, truncation, dims) is never overwritten: it is moved
//   aside to <path>.bad-<unix_ms> and start() fails (kDataLoss / kInvalidArgument naming both
//   files), or, with start_empty_on_bad_snapshot, the server starts empty and reports it in stats
//   (restore_error, snapshot_kept_aside).
// - Streams, nothing lost: each actor process is a stream (actor_id, incarnation) numbering its
//   batches 0, 1, 2, ... The receive thread takes a stream's batches in order only: a repeat
//   (sequence < expected) is dropped and counted (duplicate_batches); one ahead of expected is
//   dropped (out_of_order_batches) and the stream's nack count grows (at most once a second), which
//   asks the actor, through FlowControl, to re-send from expected. When the actor says it no longer
//   holds expected (first_retained > expected), the gap is counted in missing_batches (lost) and
//   the stream moves on. The snapshot stores every stream's position (the batches its rows hold,
//   captured atomically with the rows: ReplayBuffer::insertAll / save); once a snapshot is on disk
//   its positions are announced as durable, and actors forget what is durable. So a replay killed
//   at any moment loses nothing: restarted, it restores the snapshot and the positions, and the
//   actors re-send the rest.
// - Rate limiting (replay/rate_limiter.h, config rate.*), as flow control: a flow thread publishes
//   FlowControl{admit} on "poise_flow" whenever admit = (limiter admits inserts AND nothing is
//   staged) flips, and every 200 ms; actors hold their next batch while admit is 0, so they slow
//   down to the learner's pace (each opening lets at most one batch per actor through). The
//   receive thread always takes batches from DDS (a full reader history stalls Cyclone's delivery
//   of every other topic in this process, the sample requests included: a deadlock) and stages
//   them; staged rows enter the buffer only while the limiter admits inserts. Only past
//   kMaxStagedRows (actors ignoring flow control) does it stop taking, so DDS's own backpressure
//   blocks their writes (and, as said, this process's other topics). Sample requests wait for
//   the limiter.
// - Sampling: valid SampleRequests queue in arrival order; the head is answered with one
//   SampleReply (keyed by its learner_id, same request_id) built from ReplayBuffer::sample once
//   the rate limiter allows batch_size rows and the buffer holds max(min_size, 1) rows. A request
//   still waiting after its timeout_ms gets an empty reply (count 0, status_code
//   kDeadlineExceeded, a message saying which gate held it). A cancel (batch_size 0) drops the
//   learner's pending requests with id <= request_id without replies. A malformed or foreign
//   request is counted under rejected ("SampleRequest.fingerprint") and not answered. A reply
//   write that fails (kDeadlineExceeded) is counted in sample_write_errors.
// - Prioritized replay: the sample thread applies the learners' PriorityUpdate messages (TD errors
//   by key) through ReplayBuffer::updatePriorities; malformed ones are counted under rejected.
// - stop() is idempotent: cancels the reader, wakes and joins every thread, then writes a final
//   snapshot (when a path is set) and a final stats file. The destructor calls stop(). A snapshot
//   that fails (a full disk, a folder gone) is never silent: "snapshot_error" (the last failure,
//   "" once a later one succeeds) and "snapshot_failures" in the stats, and stop() returns the
//   final snapshot's status (poise-replay then exits 1), so the launcher stops the run.
// - A rejected message is counted under rejectionReason() of its Status ("TransitionBatch.fingerprint")
//   and logged (the first 5 per reason, then every 1000th); it never stops the server.
// - Stats JSON: {"inserted": buffer's total (restored included), "inserted_since_start", "size",
//   "capacity", "per_actor": {"<id>": transitions taken from that id's streams, the restored ones
//   included}, "restored_per_actor": {...} (of those, restored from the snapshot at start),
//   "batches_per_actor": {...} (taken since start), "missing_batches": {"<id>": batches lost for
//   good}, "duplicate_batches", "out_of_order_batches", "nacks", "streams", "replay_instance",
//   "snapshot_kept_aside", "rejected": {reason: count},
//   "snapshots_written", "snapshot_rows" (the actors' transitions the last snapshot holds, restored
//   ones included), "snapshot_path", "last_snapshot_ms", "snapshot_max_lock_ms", "restored_rows", "restore_error",
//   "fingerprint", "uptime_s", "sample_requests" (valid requests), "samples_served" (rows sent),
//   "sample_replies_empty", "sample_write_errors", "sample_requests_cancelled", "sample_requests_pending",
//   "staged_rows" (taken from DDS, waiting for the limiter), "flow_messages", "priority_updates",
//   "priority_rows" (PriorityUpdate messages applied, and their rows),
//   "rate_limiter": {"samples_per_insert", "tolerance_inserts", "min_size", "inserted", "sampled",
//   "observed_samples_per_insert", "insert_waits", "insert_wait_s", "sample_waits", "sample_wait_s"}}.
// - Thread-safe: statsJson() and counters may be read from any thread while it runs.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "common/environment.h"
#include "common/robot_model.h"
#include "common/status.h"
#include "proto/dds_transport.h"
#include "proto/wire_convert.h"
#include "replay/rate_limiter.h"
#include "replay/replay_buffer.h"

namespace poise {

struct ReplayServerConfig {
  uint32_t domain_id = 0;
  dds::NetworkConfig network;  // interface, peers, lease (proto/dds_network.h)
  std::string snapshot_path;      // empty: no snapshots, no restore
  double snapshot_every_s = 60;   // <= 0: only the final snapshot at stop()
  std::string stats_path;         // empty: no stats file
  double stats_every_s = 1.0;
  int take_max = 32;              // batches taken per wakeup (4 while the rate limiter is on, to bound its overshoot)
  RateLimiterConfig rate;         // "rate.*"; library default: off (samples_per_insert 0)
  bool start_empty_on_bad_snapshot = false;  // a bad snapshot (kept aside) is not an error

  void bind(ConfigBinder& b, const std::string& prefix = "server.");
  Status validate() const;
};

class ReplayServer {
 public:
  static Result<std::unique_ptr<ReplayServer>> create(RobotModelPtr model, EnvConfig env, ReplayConfig replay,
                                                      ReplayServerConfig server);
  ~ReplayServer();
  ReplayServer(const ReplayServer&) = delete;
  ReplayServer& operator=(const ReplayServer&) = delete;

  Status start();
  Status stop();
  // Shutdown drain: from now on every transition batch is taken whatever the rate limiter says,
  // so the actors' last batches arrive before they exit (poise-replay: on SIGUSR1).
  void drain() { limiter_->openInserts(); }

  // A thread hit an unrecoverable DDS error (its Status is in stats as "error"); main should stop.
  bool failed() const { return failed_.load(); }
  std::string statsJson() const;
  ReplayBuffer& buffer() { return *buffer_; }
  uint64_t fingerprint() const { return shape_.fingerprint; }

 private:
  using Clock = std::chrono::steady_clock;
  ReplayServer() = default;
  void receiveLoop();
  void sampleLoop();
  struct PendingRequest {
    wire::SampleRequestInfo info;
    std::chrono::steady_clock::time_point deadline;
  };
  void onSampleRequest(const poise_wire_SampleRequest& msg);
  void serveHead();
  void reply(const PendingRequest& request, const Status& served);
  void snapshotLoop();
  void statsLoop();
  void onBatch(const poise_wire_TransitionBatch& msg);
  void insertStaged();
  uint64_t stagedRows() const;
  void flowLoop();
  static constexpr uint64_t kMaxStagedRows = 32768;  // ~1 KB each with the extended state
  Status writeSnapshot();
  Status restoreSnapshot();
  // The rate limiter's sampled count, written beside the snapshot (PATH.sampled, sealed) with
  // every stats write; a restart takes the larger of it and the snapshot's (restoreSnapshot).
  std::string sampledCountPath() const;
  uint64_t readSampledCount() const;  // 0 when absent or damaged (logged)
  void writeSampledCount();           // stats thread
  std::string encodeStreams() const;  // streams_mutex_ held
  Status decodeStreams(const std::string& bytes);
  void writeStats();
  void fail(const Status& s);

  RobotModelPtr model_;
  EnvConfig env_;
  ReplayServerConfig config_;
  wire::TransitionShape shape_;
  std::unique_ptr<ReplayBuffer> buffer_;
  GoalRelabeler relabel_;  // kept to rebuild the buffer when a bad snapshot is set aside

  std::unique_ptr<dds::Participant> participant_;
  std::unique_ptr<dds::Reader> reader_;
  std::unique_ptr<dds::Writer> heartbeat_writer_;
  std::unique_ptr<dds::Reader> request_reader_, priority_reader_;
  std::vector<uint64_t> priority_keys_;   // sample thread only
  std::vector<float> priority_errors_;    // sample thread only
  std::unique_ptr<dds::Writer> reply_writer_, flow_writer_;
  using StreamKey = std::pair<uint32_t, uint64_t>;  // (actor_id, incarnation)
  struct Stream {
    uint64_t expected = 0;       // next sequence number taken (receive thread)
    uint64_t rows_taken = 0;     // rows taken, the restored ones included
    uint64_t in_buffer = 0;      // batches < this are in the buffer (set under the buffer's lock)
    uint64_t rows_in_buffer = 0;
    uint64_t durable = 0;        // batches < this are in the last snapshot on disk
    uint64_t batches = 0, duplicates = 0, out_of_order = 0, lost = 0;
    uint32_t nacks = 0;
    Clock::time_point last_nack{}, last_seen{};
  };
  struct StagedBatch {
    StreamKey stream;
    uint64_t sequence_number;
    wire::TransitionRows rows;
  };
  std::deque<StagedBatch> staged_;  // receive thread only
  SampleBatch sample_scratch_;  // sample thread only
  std::deque<PendingRequest> pending_;  // sample thread only
  std::unique_ptr<RateLimiter> limiter_;

  std::thread receive_thread_, sample_thread_, snapshot_thread_, stats_thread_, flow_thread_;
  std::atomic<bool> stopping_{false}, failed_{false}, started_{false}, stopped_{false};
  std::mutex wake_mutex_;
  std::condition_variable wake_;  // snapshot and stats threads wait on it (guarded by wake_mutex_)

  uint64_t replay_instance_ = 0;
  std::vector<TransitionView> insert_views_;  // receive thread only

  // Innermost lock: taken alone, or under the buffer's lock (insertAll, save); never the reverse.
  mutable std::mutex streams_mutex_;
  std::map<StreamKey, Stream> streams_;
  std::map<uint32_t, uint64_t> restored_per_actor_;
  std::atomic<bool> streams_changed_{false};  // a nack: the flow thread publishes at once

  mutable std::mutex counters_mutex_;  // guards everything below
  std::map<std::string, uint64_t> rejected_;
  uint64_t sample_requests_ = 0, samples_served_ = 0, sample_replies_empty_ = 0, sample_write_errors_ = 0,
           sample_requests_cancelled_ = 0, sample_requests_pending_ = 0, flow_messages_ = 0, staged_rows_ = 0,
           priority_updates_ = 0, priority_rows_ = 0;
  uint64_t inserted_since_start_ = 0, snapshots_written_ = 0, snapshot_rows_ = 0, restored_rows_ = 0, heartbeat_seq_ = 0;
  double last_snapshot_ms_ = 0;
  uint64_t snapshot_failures_ = 0;
  uint64_t restored_sampled_ = 0, last_sampled_written_ = 0;
  std::string snapshot_error_;  // the last snapshot's failure; "" once one succeeds
  double sample_write_s_ = 0, sample_write_max_s_ = 0;  // time spent in the sample replies' dds_write
  std::string restore_error_, error_, snapshot_kept_aside_;
  std::chrono::steady_clock::time_point started_at_;
};

}  // namespace poise
