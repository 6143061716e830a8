// RateLimiter: Reverb's SampleToInsertRatio for the replay server. Keeps the rows sampled by the
// learner in step with the rows inserted by the actors, so the service trains at the same
// samples-per-insert ratio as the in-process trainer (learner.batch_size * train.updates_per_step
// sampled rows per inserted row) whatever the number or speed of the actors.
//
// Contract (counts in rows):
// - With I rows inserted and S rows sampled, diff = I * samples_per_insert - S. Sampling B rows is
//   allowed when I >= min_size and diff - B >= min_size * samples_per_insert - tolerance; inserting
//   is allowed when I < min_size or diff <= min_size * samples_per_insert + tolerance, where
//   tolerance = tolerance_inserts * samples_per_insert. So after warm-up the learner trails the
//   ratio by at most tolerance_inserts inserts' worth of samples and the actors run at most
//   tolerance_inserts rows ahead of it.
// - Never deadlocks: when inserts are blocked a sample is always allowed (even one larger than
//   the tolerance band), and a blocked sample implies inserts are allowed.
// - samples_per_insert <= 0 disables the ratio: only min_size gates sampling, inserts never wait.
// - awaitInsert()/awaitSample() block up to their timeout and return kOk, kDeadlineExceeded
//   (timed out; the caller keeps its rows) or kCancelled (cancel() was called: shutdown). They do
//   not reserve: the caller then records what it did with inserted()/sampled(). One inserter and
//   one sampler thread at a time is the intended use; all methods are thread-safe.
// - Counters persist across restarts through restore() (the replay's snapshot holds them).
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>

#include "common/config.h"
#include "common/status.h"

namespace poise {

struct RateLimiterConfig {
  int64_t min_size = 1;               // rows before the first sample (the learner's warm-up)
  double samples_per_insert = -1;     // < 0: derive from the preset (batch_size * updates_per_step); 0: off
  double tolerance_inserts = 2000;    // slack of the ratio, in inserted rows

  void bind(ConfigBinder& b, const std::string& prefix = "rate.");
  Status validate() const;
};

struct RateLimiterStats {
  uint64_t inserted = 0, sampled = 0;
  uint64_t insert_waits = 0, sample_waits = 0;          // calls that had to wait
  uint64_t insert_timeouts = 0, sample_timeouts = 0;
  double insert_wait_s = 0, sample_wait_s = 0;          // total time spent waiting
};

class RateLimiter {
 public:
  explicit RateLimiter(RateLimiterConfig config);

  Status awaitInsert(std::chrono::milliseconds timeout);
  Status awaitSample(int64_t rows, std::chrono::milliseconds timeout);
  void inserted(int64_t rows);
  void sampled(int64_t rows);
  void restore(uint64_t inserted_rows, uint64_t sampled_rows);
  void cancel();  // wakes every waiter with kCancelled, now and later
  // Admits every insert from now on (shutdown drain: the actors' last batches must not be lost).
  void openInserts();

  // Counts every change of the counters or state; awaitChange() blocks until it differs from
  // `seen` or the timeout passes, and returns the current count (the flow-control publisher).
  uint64_t changes() const;
  uint64_t awaitChange(uint64_t seen, std::chrono::milliseconds timeout);
  void notifyChange();  // something the caller derives from the gate changed (wakes awaitChange)

  bool canInsert() const;
  bool ratioActive() const;  // samples_per_insert > 0 and warm-up (min_size inserts) done
  bool canSample(int64_t rows) const;
  RateLimiterStats stats() const;
  const RateLimiterConfig& config() const { return config_; }

 private:
  bool canInsertLocked() const;
  bool canSampleLocked(int64_t rows) const;
  RateLimiterConfig config_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  bool cancelled_ = false, inserts_open_ = false;
  uint64_t changes_ = 0;
  RateLimiterStats stats_;
};

}  // namespace poise
