// ReplayBuffer: the FIFO experience store of the learner (DDPG/TD3), with uniform or proportional
// prioritized sampling (PER, Schaul et al. 2016, on a sum tree) and hindsight goal relabeling (HER,
// Andrychowicz et al. 2017, "future" strategy).
//
// Storage: one flat std::vector per field (capacity x dim floats, row-major), grown geometrically
// as the buffer fills (so a small buffer never allocates the full capacity); no per-transition heap
// allocation. When full, insert() overwrites the oldest transition. The prioritized sum tree is
// allocated at construction (next power of two >= capacity leaves, 16 bytes each). Footprint: 4 bytes
// per float plus 26 per row (flags and ids), e.g. 510 bytes per row for state 52,
// action 13, goal 3, so 5e5 rows take about 255 MB, plus 8 MB of tree and ~8 bytes per row of index.
//
// Keys: every inserted transition gets a key, its insertion sequence number (0, 1, 2, ...; it survives
// save/load). A key is live while its transition is in the buffer; updatePriorities() ignores keys
// that are not (evicted, or never issued).
//
// Prioritized sampling: rows are drawn independently (with replacement) with P(i) = p_i / sum p, where
// p_i = (|td_i| + 1e-6)^alpha after updatePriorities() and the largest p seen so far (initially 1)
// for a new transition. Importance weight w_i = (N * P(i))^-beta / max_j w_j over the batch.
//
// Hindsight: a drawn transition is relabeled with probability her_fraction; its new goal is the
// achieved_goal of a uniformly chosen live transition of the same (actor_id, episode) with
// step >= its own step (itself included). An index from (actor_id, episode) to its live slots, sorted
// by step, is maintained on insert and eviction, because actors' episodes interleave in the ring.
//
// Threading: every public method may be called from any thread at any time. One internal mutex
// guards all state; critical sections are row copies and tree updates. sample() draws and copies the
// rows under the lock and calls the GoalRelabeler after releasing it (so the relabeler may be slow or
// call back into the buffer). save() allocates its copy first, memcpys the live rows in chunks of
// kSaveChunkRows under the lock (inserts and samples wait at most one chunk, ~1-2 ms; the snapshot
// is the buffer as save() found it, minus any oldest rows overwritten before they were copied; a
// copy cut by more than half starts over, and the third attempt copies in one lock hold),
// then writes the file without it; load() reads and
// verifies the file and rebuilds the tree and episode index without the lock, then swaps them in.
// No method blocks except on that mutex and, for save()/load(), on file I/O.
//
// Errors: bad configuration and bad files are Status values (create(), validate(), save(), load());
// misuse inside the process (null row pointers, mismatched vector sizes) aborts via POISE_DEMAND.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "common/config.h"
#include "common/rng.h"
#include "common/status.h"
#include "common/transition.h"

namespace poise {

struct ReplayConfig {
  int capacity = 500000;             // FIFO: the oldest transition is evicted when full (paper: 5e5)
  std::string sampler = "uniform";   // "uniform" or "prioritized" (proportional PER; sum tree)
  double priority_exponent = 0.6;    // alpha of PER, >= 0
  double importance_exponent = 0.4;  // beta of PER, in [0, 1] (weights normalised by their max in the batch)
  double her_fraction = 0.0;         // in [0, 1]: fraction of sampled transitions whose goal is relabeled
  uint64_t seed = 1;                 // of the sampling stream; same seed and call order, same batches

  void bind(ConfigBinder& b, const std::string& prefix = "replay.");
  // Errors name the field, e.g. "replay.capacity: must be > 0".
  Status validate() const;
};

// Rewrites the goal of one sampled transition in place: given the new goal it must update the goal
// entries of state and next_state and recompute reward and terminal. Supplied by the environment.
// Called without the buffer's lock held, from the thread that called sample().
using GoalRelabeler = std::function<void(float* state, float* next_state, float* reward, float* terminal,
                                         const float* new_goal, bool safe)>;

class ReplayBuffer {
 public:
  // Demands valid dims and config (POISE_DEMAND) and a relabeler when her_fraction > 0; use create()
  // at boundaries, which returns those errors as a Status instead.
  ReplayBuffer(ReplayDims dims, ReplayConfig config, GoalRelabeler relabel = nullptr);
  static Result<std::unique_ptr<ReplayBuffer>> create(ReplayDims dims, ReplayConfig config,
                                                      GoalRelabeler relabel = nullptr);
  ReplayBuffer(const ReplayBuffer&) = delete;
  ReplayBuffer& operator=(const ReplayBuffer&) = delete;

  // Copies one transition in, evicting the oldest when full. O(log n) with the sum tree; a new
  // transition gets the largest priority seen so far.
  void insert(const TransitionView& t);
  // Inserts `rows` under one hold of the lock, then calls `under_lock` (if set) still holding it:
  // a save() sees either none or all of them, together with what under_lock recorded (the replay
  // server's per-actor stream positions, kept consistent with its snapshot's rows this way).
  // under_lock must not call back into the buffer.
  void insertAll(const std::vector<TransitionView>& rows, const std::function<void()>& under_lock = nullptr);

  // Fills `out` with batch_size transitions drawn with replacement; returns false (and leaves `out`
  // empty) when batch_size <= 0 or the buffer holds fewer than max(min_size, 1) transitions.
  bool sample(int batch_size, SampleBatch* out, size_t min_size = 1);

  // priority = (|td| + 1e-6)^alpha for each live key; stale keys and non-finite errors are ignored.
  // No-op for the uniform sampler. keys and td_errors must have the same length.
  void updatePriorities(const std::vector<uint64_t>& keys, const std::vector<float>& td_errors);

  size_t size() const;
  int capacity() const { return config_.capacity; }
  uint64_t inserted() const;  // transitions ever inserted (restored by load())
  double lastSaveMaxLockMs() const;  // longest the last save() held the lock, ms
  uint64_t sampled() const;   // rows ever returned by sample() (restored by load())
  const ReplayDims& dims() const { return dims_; }
  const ReplayConfig& config() const { return config_; }

  // Snapshot: writes every live transition (oldest first, with its priority), the counters, a format
  // version and the dims to `path` atomically (write path.tmp, fsync, rename), followed by a 64-bit
  // FNV-1a checksum of everything before it. Host byte order (little-endian on our targets).
  // `capture_extra`, if set, is called under the lock at the moment the copy is taken (the rows it
  // sees are exactly the snapshot's) and its bytes (at most 64 MiB) are stored in the file, under
  // the checksum; load() hands them back. It must not call back into the buffer.
  Status save(const std::string& path, const std::function<std::string()>& capture_extra = nullptr) const;
  // Replaces the contents and counters with a snapshot (the sampling stream is not part of it).
  // Rejects, leaving the buffer unchanged, a missing file (notFound), a truncated or corrupt one
  // (dataLoss) and one whose version or dims do not match (invalidArgument); messages name the file
  // and the field. A snapshot larger than this buffer's capacity keeps its newest rows. `extra`
  // (if set) receives the bytes save() stored (empty for a snapshot without them, or of format 1).
  Status load(const std::string& path, std::string* extra = nullptr);

 private:
  // Flat per-field arrays; `rows` rows are allocated, the live ones are tracked by the ring below.
  struct Columns {
    size_t rows = 0;
    std::vector<float> state, action, reward, next_state, achieved_goal;
    std::vector<uint8_t> terminal, safe;
    std::vector<uint32_t> actor_id, step;
    std::vector<uint64_t> episode, policy_version;
    std::vector<double> priority;  // only filled in snapshots; the live buffer keeps priorities in the tree
    void resizeRows(size_t n, const ReplayDims& d, bool with_priority);
    void dropFront(size_t n, const ReplayDims& d);  // removes the first n rows
  };

  // Proportional sampling in O(log n): leaves hold priorities, inner nodes the sums of their children.
  class SumTree {
   public:
    void init(size_t capacity);
    bool empty() const { return nodes_.empty(); }
    void set(size_t leaf, double priority);
    double get(size_t leaf) const { return nodes_[leaves_ + leaf]; }
    double total() const { return nodes_[1]; }
    // The leaf whose cumulative interval contains mass in [0, total()); never a zero-priority leaf.
    size_t find(double mass) const;

   private:
    size_t leaves_ = 0;
    std::vector<double> nodes_;  // 1-based heap layout: node i has children 2i, 2i+1
  };

  struct EpisodeKey {
    uint32_t actor_id;
    uint64_t episode;
    bool operator==(const EpisodeKey&) const = default;
  };
  struct EpisodeKeyHash {
    size_t operator()(const EpisodeKey& k) const {
      return static_cast<size_t>(k.episode * 0x9E3779B97F4A7C15ull ^ (uint64_t{k.actor_id} << 1));
    }
  };
  struct EpisodeMember {
    uint32_t step;
    uint32_t slot;
  };
  using EpisodeIndex = std::unordered_map<EpisodeKey, std::vector<EpisodeMember>, EpisodeKeyHash>;  // sorted by step

  // Adds `slot` of `columns` to `index`; used on insert and to rebuild the index on load.
  static void indexAdd(const Columns& columns, size_t slot, EpisodeIndex* index);
  // All of these expect mutex_ held.
  void growStorageFor(size_t slot);
  void writeRow(size_t slot, const TransitionView& t);
  void insertLocked(const TransitionView& t);  // mutex_ held
  void indexRemove(size_t slot);
  uint64_t keyOfSlot(size_t slot) const;
  bool slotOfKey(uint64_t key, size_t* slot) const;
  size_t drawSlot();
  void copyRow(size_t slot, int row, SampleBatch* out) const;

  const ReplayDims dims_;
  const ReplayConfig config_;
  const GoalRelabeler relabel_;
  const bool prioritized_;

  mutable std::mutex mutex_;
  Columns columns_;
  SumTree tree_;
  EpisodeIndex episodes_;
  Rng rng_;
  size_t head_ = 0;   // next slot to write; when full, also the oldest live slot
  size_t size_ = 0;   // live transitions
  uint64_t inserted_ = 0;
  uint64_t generation_ = 0;           // bumped by load(): a save() in progress must not mix two buffers
  mutable double last_save_max_lock_ms_ = 0;  // written by the const save()
  static constexpr size_t kSaveChunkRows = 4096;  // ~2 MB (paper rows) to ~4 MB (extended rows) per lock hold
  uint64_t sampled_ = 0;
  double max_priority_ = 1.0;
};

}  // namespace poise
