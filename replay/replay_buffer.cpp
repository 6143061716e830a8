#include "replay/replay_buffer.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <limits>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <tuple>

namespace poise {

namespace {

constexpr char kMagic[8] = {'P', 'O', 'I', 'S', 'E', 'R', 'B', '\0'};
// 2: `reserved` is the length of the caller's extra bytes, stored after the rows (1: always 0).
constexpr uint32_t kFormatVersion = 2;
constexpr uint32_t kMaxExtraBytes = 64u << 20;
constexpr size_t kMinGrowRows = 1024;
constexpr double kPriorityEpsilon = 1e-6;  // keeps a zero-error transition drawable

// Fixed-size part of a snapshot, written field by field (no struct padding in the file).
struct SnapshotHeader {
  uint32_t version = kFormatVersion;
  int32_t state = 0, action = 0, goal = 0;
  uint32_t reserved = 0;
  uint64_t count = 0, inserted = 0, sampled = 0;
  double max_priority = 1.0;
};
constexpr size_t kHeaderBytes = sizeof(kMagic) + 4 + 3 * 4 + 4 + 3 * 8 + 8;
constexpr size_t kChecksumBytes = 8;

size_t rowBytes(const ReplayDims& d) {
  const size_t floats = 2 * static_cast<size_t>(d.state) + d.action + 1 + d.goal;
  // floats, terminal, safe, actor_id, episode, step, policy_version, priority
  return floats * 4 + 1 + 1 + 4 + 8 + 4 + 8 + 8;
}

// 64-bit FNV-1a, incremental.
struct Fnv1a {
  uint64_t hash = 14695981039346656037ull;
  void update(const void* data, size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    uint64_t h = hash;
    for (size_t i = 0; i < n; ++i) {
      h ^= p[i];
      h *= 1099511628211ull;
    }
    hash = h;
  }
};

std::string errnoText() { return std::strerror(errno); }

Status ioError(const std::string& path, const std::string& what) {
  return Status(StatusCode::kUnavailable, path + ": " + what + ": " + errnoText());
}

// Buffered writer that checksums everything it writes.
class FileWriter {
 public:
  explicit FileWriter(int fd) : fd_(fd) { buffer_.reserve(kBufferBytes); }
  bool write(const void* data, size_t n) {
    fnv_.update(data, n);
    return writeRaw(data, n);
  }
  bool writeRaw(const void* data, size_t n) {
    const auto* p = static_cast<const char*>(data);
    if (buffer_.size() + n <= kBufferBytes) {
      buffer_.insert(buffer_.end(), p, p + n);
      return true;
    }
    if (!flush()) return false;
    if (n <= kBufferBytes) {
      buffer_.insert(buffer_.end(), p, p + n);
      return true;
    }
    return writeAll(p, n);
  }
  template <typename T>
  bool writeVector(const std::vector<T>& v) { return write(v.data(), v.size() * sizeof(T)); }
  bool flush() {
    const bool ok = writeAll(buffer_.data(), buffer_.size());
    buffer_.clear();
    return ok;
  }
  uint64_t checksum() const { return fnv_.hash; }

 private:
  static constexpr size_t kBufferBytes = 1 << 20;
  bool writeAll(const char* p, size_t n) {
    while (n > 0) {
      const ssize_t w = ::write(fd_, p, n);
      if (w < 0) {
        if (errno == EINTR) continue;
        return false;
      }
      p += w;
      n -= static_cast<size_t>(w);
    }
    return true;
  }
  int fd_;
  std::vector<char> buffer_;
  Fnv1a fnv_;
};

// Reader that checksums everything it reads; reads straight into the destination arrays.
class FileReader {
 public:
  explicit FileReader(int fd) : fd_(fd) {}
  bool read(void* data, size_t n) {
    if (!readRaw(data, n)) return false;
    fnv_.update(data, n);
    return true;
  }
  bool readRaw(void* data, size_t n) {
    auto* p = static_cast<char*>(data);
    while (n > 0) {
      const ssize_t r = ::read(fd_, p, n);
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) return false;
      p += r;
      n -= static_cast<size_t>(r);
    }
    return true;
  }
  template <typename T>
  bool readVector(std::vector<T>* v) { return read(v->data(), v->size() * sizeof(T)); }
  uint64_t checksum() const { return fnv_.hash; }

 private:
  int fd_;
  Fnv1a fnv_;
};

// Closes a file descriptor on scope exit.
struct FdCloser {
  int fd;
  ~FdCloser() {
    if (fd >= 0) ::close(fd);
  }
};

template <typename T>
void growTo(std::vector<T>& v, size_t n) {
  // Exact reserve: the growth policy is decided by the caller, not by the vector's doubling.
  if (v.capacity() < n) v.reserve(n);
  v.resize(n);
}

template <typename T>
void copyRows(const std::vector<T>& from, size_t from_row, std::vector<T>& to, size_t to_row, size_t rows,
              size_t width) {
  if (rows == 0 || width == 0) return;
  std::memcpy(to.data() + to_row * width, from.data() + from_row * width, rows * width * sizeof(T));
}

template <typename T>
void eraseFrontRows(std::vector<T>& v, size_t rows, size_t width) {
  v.erase(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(rows * width));
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Config

void ReplayConfig::bind(ConfigBinder& b, const std::string& p) {
  b.bind(p + "capacity", &capacity);
  b.bind(p + "sampler", &sampler);
  b.bind(p + "priority_exponent", &priority_exponent);
  b.bind(p + "importance_exponent", &importance_exponent);
  b.bind(p + "her_fraction", &her_fraction);
  b.bind(p + "seed", &seed);
}

Status ReplayConfig::validate() const {
  if (capacity <= 0) return invalidArgument("replay.capacity: must be > 0");
  if (sampler != "uniform" && sampler != "prioritized")
    return invalidArgument("replay.sampler: expected 'uniform' or 'prioritized', got '" + sampler + "'");
  if (!(std::isfinite(priority_exponent) && priority_exponent >= 0.0))
    return invalidArgument("replay.priority_exponent: must be finite and >= 0");
  if (!(importance_exponent >= 0.0 && importance_exponent <= 1.0))
    return invalidArgument("replay.importance_exponent: must be in [0, 1]");
  if (!(her_fraction >= 0.0 && her_fraction <= 1.0)) return invalidArgument("replay.her_fraction: must be in [0, 1]");
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// Storage and sum tree

void ReplayBuffer::Columns::resizeRows(size_t n, const ReplayDims& d, bool with_priority) {
  rows = n;
  growTo(state, n * d.state);
  growTo(action, n * d.action);
  growTo(reward, n);
  growTo(next_state, n * d.state);
  growTo(achieved_goal, n * d.goal);
  growTo(terminal, n);
  growTo(safe, n);
  growTo(actor_id, n);
  growTo(step, n);
  growTo(episode, n);
  growTo(policy_version, n);
  if (with_priority) growTo(priority, n);
}

void ReplayBuffer::Columns::dropFront(size_t n, const ReplayDims& d) {
  auto drop = [n](auto& v, size_t width) { v.erase(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(std::min(v.size(), n * width))); };
  drop(state, d.state);
  drop(action, d.action);
  drop(reward, 1);
  drop(next_state, d.state);
  drop(achieved_goal, d.goal);
  drop(terminal, 1);
  drop(safe, 1);
  drop(actor_id, 1);
  drop(step, 1);
  drop(episode, 1);
  drop(policy_version, 1);
  drop(priority, 1);
  rows -= std::min(rows, n);
}

void ReplayBuffer::SumTree::init(size_t capacity) {
  leaves_ = 1;
  while (leaves_ < capacity) leaves_ *= 2;
  nodes_.assign(2 * leaves_, 0.0);
}

void ReplayBuffer::SumTree::set(size_t leaf, double priority) {
  size_t i = leaves_ + leaf;
  nodes_[i] = priority;
  // Recompute sums from the children (rather than adding deltas) so rounding never accumulates.
  for (i /= 2; i >= 1; i /= 2) nodes_[i] = nodes_[2 * i] + nodes_[2 * i + 1];
}

size_t ReplayBuffer::SumTree::find(double mass) const {
  size_t i = 1;
  while (i < leaves_) {
    const double left = nodes_[2 * i];
    if (mass < left) {
      i = 2 * i;
    } else if (nodes_[2 * i + 1] > 0.0) {
      mass -= left;
      i = 2 * i + 1;
    } else {
      i = 2 * i;  // mass rounded up to the total: stay in the last non-empty subtree
    }
  }
  return i - leaves_;
}

// ---------------------------------------------------------------------------------------------
// Construction

ReplayBuffer::ReplayBuffer(ReplayDims dims, ReplayConfig config, GoalRelabeler relabel)
    : dims_(dims),
      config_(std::move(config)),
      relabel_(std::move(relabel)),
      prioritized_(config_.sampler == "prioritized"),
      rng_(config_.seed) {
  POISE_DEMAND(dims_.validate().ok());
  POISE_DEMAND(config_.validate().ok());
  POISE_DEMAND(config_.her_fraction == 0.0 || (relabel_ && dims_.goal > 0));
  if (prioritized_) tree_.init(static_cast<size_t>(config_.capacity));
}

Result<std::unique_ptr<ReplayBuffer>> ReplayBuffer::create(ReplayDims dims, ReplayConfig config,
                                                           GoalRelabeler relabel) {
  POISE_RETURN_IF_ERROR(dims.validate());
  POISE_RETURN_IF_ERROR(config.validate());
  if (config.her_fraction > 0.0 && dims.goal <= 0)
    return invalidArgument("replay.her_fraction: hindsight needs replay.dims.goal > 0");
  if (config.her_fraction > 0.0 && !relabel)
    return invalidArgument("replay.her_fraction: hindsight needs a goal relabeler from the environment");
  return std::make_unique<ReplayBuffer>(dims, std::move(config), std::move(relabel));
}

// ---------------------------------------------------------------------------------------------
// Ring bookkeeping (mutex_ held)

void ReplayBuffer::growStorageFor(size_t slot) {
  if (slot < columns_.rows) return;
  const size_t cap = static_cast<size_t>(config_.capacity);
  const size_t rows = std::min(cap, std::max({slot + 1, kMinGrowRows, 2 * columns_.rows}));
  columns_.resizeRows(rows, dims_, false);
}

void ReplayBuffer::writeRow(size_t slot, const TransitionView& t) {
  Columns& c = columns_;
  std::memcpy(&c.state[slot * dims_.state], t.state, sizeof(float) * dims_.state);
  std::memcpy(&c.action[slot * dims_.action], t.action, sizeof(float) * dims_.action);
  std::memcpy(&c.next_state[slot * dims_.state], t.next_state, sizeof(float) * dims_.state);
  if (dims_.goal > 0) std::memcpy(&c.achieved_goal[slot * dims_.goal], t.achieved_goal, sizeof(float) * dims_.goal);
  c.reward[slot] = t.reward;
  c.terminal[slot] = t.terminal ? 1 : 0;
  c.safe[slot] = t.safe ? 1 : 0;
  c.actor_id[slot] = t.actor_id;
  c.episode[slot] = t.episode;
  c.step[slot] = t.step;
  c.policy_version[slot] = t.policy_version;
}

void ReplayBuffer::indexAdd(const Columns& columns, size_t slot, EpisodeIndex* index) {
  auto& members = (*index)[EpisodeKey{columns.actor_id[slot], columns.episode[slot]}];
  const EpisodeMember m{columns.step[slot], static_cast<uint32_t>(slot)};
  // Steps of one episode normally arrive in order, so this is an append.
  if (members.empty() || members.back().step <= m.step) {
    members.push_back(m);
  } else {
    auto at = std::upper_bound(members.begin(), members.end(), m.step,
                               [](uint32_t s, const EpisodeMember& e) { return s < e.step; });
    members.insert(at, m);
  }
}

void ReplayBuffer::indexRemove(size_t slot) {
  auto it = episodes_.find(EpisodeKey{columns_.actor_id[slot], columns_.episode[slot]});
  POISE_DEMAND(it != episodes_.end());
  auto& members = it->second;
  // The evicted row is its episode's oldest, so normally the front.
  auto m = std::find_if(members.begin(), members.end(), [&](const EpisodeMember& e) { return e.slot == slot; });
  POISE_DEMAND(m != members.end());
  members.erase(m);
  if (members.empty()) episodes_.erase(it);
}

uint64_t ReplayBuffer::keyOfSlot(size_t slot) const {
  const size_t cap = static_cast<size_t>(config_.capacity);
  const size_t age = (head_ + cap - 1 - slot) % cap;  // 0 for the newest row
  return inserted_ - 1 - age;
}

bool ReplayBuffer::slotOfKey(uint64_t key, size_t* slot) const {
  if (key >= inserted_) return false;
  const uint64_t age = inserted_ - 1 - key;
  if (age >= size_) return false;  // evicted
  const size_t cap = static_cast<size_t>(config_.capacity);
  *slot = (head_ + cap - 1 - static_cast<size_t>(age)) % cap;
  return true;
}

size_t ReplayBuffer::drawSlot() {
  if (!prioritized_) return static_cast<size_t>(rng_.below(size_));  // live slots are [0, size_)
  const size_t slot = tree_.find(rng_.uniform() * tree_.total());
  POISE_DEMAND(slot < size_);
  return slot;
}

void ReplayBuffer::copyRow(size_t slot, int row, SampleBatch* out) const {
  const Columns& c = columns_;
  const size_t r = static_cast<size_t>(row);
  std::memcpy(&out->state[r * dims_.state], &c.state[slot * dims_.state], sizeof(float) * dims_.state);
  std::memcpy(&out->action[r * dims_.action], &c.action[slot * dims_.action], sizeof(float) * dims_.action);
  std::memcpy(&out->next_state[r * dims_.state], &c.next_state[slot * dims_.state], sizeof(float) * dims_.state);
  out->reward[r] = c.reward[slot];
  out->terminal[r] = c.terminal[slot] ? 1.0f : 0.0f;
  out->safe[r] = c.safe[slot];
  out->policy_version[r] = c.policy_version[slot];
  out->key[r] = keyOfSlot(slot);
}

// ---------------------------------------------------------------------------------------------
// Insert, sample, priorities

void ReplayBuffer::insert(const TransitionView& t) {
  POISE_DEMAND(t.state && t.action && t.next_state && (dims_.goal == 0 || t.achieved_goal));
  std::lock_guard<std::mutex> lock(mutex_);
  insertLocked(t);
}

void ReplayBuffer::insertAll(const std::vector<TransitionView>& rows, const std::function<void()>& under_lock) {
  for (const TransitionView& t : rows) POISE_DEMAND(t.state && t.action && t.next_state && (dims_.goal == 0 || t.achieved_goal));
  std::lock_guard<std::mutex> lock(mutex_);
  for (const TransitionView& t : rows) insertLocked(t);
  if (under_lock) under_lock();
}

void ReplayBuffer::insertLocked(const TransitionView& t) {
  const size_t cap = static_cast<size_t>(config_.capacity);
  if (size_ == cap) {
    indexRemove(head_);  // evict the oldest; its row is overwritten below
  } else {
    growStorageFor(head_);
  }
  writeRow(head_, t);
  if (prioritized_) tree_.set(head_, max_priority_);
  indexAdd(columns_, head_, &episodes_);
  head_ = (head_ + 1) % cap;
  if (size_ < cap) ++size_;
  ++inserted_;
}

bool ReplayBuffer::sample(int batch_size, SampleBatch* out, size_t min_size) {
  POISE_DEMAND(out != nullptr);
  if (batch_size <= 0) {
    out->clear();
    return false;
  }
  // Size the batch before taking the lock: allocation is the slow part of a first call.
  const size_t n = static_cast<size_t>(batch_size);
  out->size = batch_size;
  out->state.resize(n * dims_.state);
  out->action.resize(n * dims_.action);
  out->next_state.resize(n * dims_.state);
  out->reward.resize(n);
  out->terminal.resize(n);
  out->weight.resize(n);
  out->key.resize(n);
  out->policy_version.resize(n);
  out->relabeled.assign(n, 0);
  out->hindsight_goal.assign(n * dims_.goal, 0.0f);
  out->safe.resize(n);

  const bool hindsight = config_.her_fraction > 0.0;
  double live = 0.0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (size_ < std::max<size_t>(min_size, 1)) {
      out->clear();
      return false;
    }
    live = static_cast<double>(size_);
    const double total = prioritized_ ? tree_.total() : 1.0;
    for (int row = 0; row < batch_size; ++row) {
      const size_t slot = drawSlot();
      copyRow(slot, row, out);
      // Stash P(i) in weight; turned into an importance weight after the lock is released.
      out->weight[row] = prioritized_ ? static_cast<float>(tree_.get(slot) / total) : 1.0f;
      if (hindsight && rng_.uniform() < config_.her_fraction) {
        const auto it = episodes_.find(EpisodeKey{columns_.actor_id[slot], columns_.episode[slot]});
        POISE_DEMAND(it != episodes_.end());
        const auto& members = it->second;
        const auto first = std::lower_bound(members.begin(), members.end(), columns_.step[slot],
                                            [](const EpisodeMember& e, uint32_t s) { return e.step < s; });
        const size_t choices = static_cast<size_t>(members.end() - first);  // >= 1: the row itself
        POISE_DEMAND(choices >= 1);
        const size_t future = first[static_cast<std::ptrdiff_t>(rng_.below(choices))].slot;
        std::memcpy(&out->hindsight_goal[row * dims_.goal], &columns_.achieved_goal[future * dims_.goal],
                    sizeof(float) * dims_.goal);
        out->relabeled[row] = 1;
      }
    }
    sampled_ += n;
  }

  if (prioritized_) {
    // w_i = (N P(i))^-beta / max_j w_j; the largest weight belongs to the smallest P in the batch.
    const double beta = config_.importance_exponent;
    const float min_p = *std::min_element(out->weight.begin(), out->weight.end());
    const double max_w = std::pow(live * min_p, -beta);
    for (float& w : out->weight) w = static_cast<float>(std::pow(live * w, -beta) / max_w);
  }
  if (hindsight) {
    for (size_t row = 0; row < n; ++row) {
      if (!out->relabeled[row]) continue;
      relabel_(&out->state[row * dims_.state], &out->next_state[row * dims_.state], &out->reward[row],
               &out->terminal[row], &out->hindsight_goal[row * dims_.goal], out->safe[row] != 0);
    }
  }
  return true;
}

void ReplayBuffer::updatePriorities(const std::vector<uint64_t>& keys, const std::vector<float>& td_errors) {
  POISE_DEMAND(keys.size() == td_errors.size());
  if (!prioritized_) return;
  // The powers are computed outside the lock.
  std::vector<double> priority(keys.size());
  for (size_t i = 0; i < keys.size(); ++i) {
    const double td = td_errors[i];
    priority[i] = std::isfinite(td) ? std::pow(std::fabs(td) + kPriorityEpsilon, config_.priority_exponent) : -1.0;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  for (size_t i = 0; i < keys.size(); ++i) {
    size_t slot = 0;
    if (priority[i] <= 0.0 || !slotOfKey(keys[i], &slot)) continue;
    tree_.set(slot, priority[i]);
    max_priority_ = std::max(max_priority_, priority[i]);
  }
}

size_t ReplayBuffer::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return size_;
}

double ReplayBuffer::lastSaveMaxLockMs() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_save_max_lock_ms_;
}

uint64_t ReplayBuffer::inserted() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return inserted_;
}

uint64_t ReplayBuffer::sampled() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return sampled_;
}

// ---------------------------------------------------------------------------------------------
// Snapshots. Layout (host byte order):
//   magic[8] "POISERB\0", u32 version, i32 state, i32 action, i32 goal, u32 reserved,
//   u64 count, u64 inserted, u64 sampled, f64 max_priority,
//   then per field, count rows each, oldest first: state f32, action f32, reward f32, next_state f32,
//   terminal u8, achieved_goal f32, safe u8, actor_id u32, episode u64, step u32, policy_version u64,
//   priority f64; then u64 FNV-1a of every preceding byte.

Status ReplayBuffer::save(const std::string& path, const std::function<std::string()>& capture_extra) const {
  Columns snap;
  SnapshotHeader h;
  h.state = dims_.state;
  h.action = dims_.action;
  h.goal = dims_.goal;
  // The copy is the buffer as it was when save() started (n0 rows, oldest first), taken in chunks
  // of kSaveChunkRows with the lock released in between, so inserts and samples wait at most one
  // chunk's memcpy. Inserts meanwhile overwrite the oldest rows first, the ones the copy takes
  // first; a row overwritten before it was copied cuts the snapshot's start after it (never a hole).
  // If inserts outrun the copy and cut more than half of it, it starts over; the third attempt
  // copies in one lock hold (the old way), so a snapshot is never emptied by a fast producer.
  size_t n0 = 0, head0 = 0, cut = 0;
  uint64_t inserted0 = 0, generation0 = 0;
  std::string extra;
  double max_lock_ms = 0;
  const size_t cap = static_cast<size_t>(config_.capacity);
  const size_t S = dims_.state, A = dims_.action, G = dims_.goal;
  for (int attempt = 0; attempt < 3; ++attempt) {
    const size_t chunk_rows = attempt < 2 ? kSaveChunkRows : std::numeric_limits<size_t>::max();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      n0 = size_;
      head0 = head_;
      inserted0 = inserted_;
      generation0 = generation_;
      h.sampled = sampled_;
      h.max_priority = max_priority_;
      if (capture_extra) extra = capture_extra();
    }
    snap.resizeRows(n0, dims_, true);  // allocated (and faulted in) without the lock
    cut = 0;  // rows [0, cut) of the copy are dropped (overwritten before they were copied)
    for (size_t r = 0; r < n0;) {
      const auto t0 = std::chrono::steady_clock::now();
      std::lock_guard<std::mutex> lock(mutex_);
      if (generation_ != generation0) return Status(StatusCode::kFailedPrecondition, path + ": buffer reloaded during save");
      const size_t since = static_cast<size_t>(inserted_ - inserted0);
      const size_t gone = n0 + since > cap ? std::min(n0, n0 + since - cap) : 0;
      if (gone > r) r = cut = gone;
      const size_t end = n0 - r <= chunk_rows ? n0 : r + chunk_rows;
      const Columns& c = columns_;
      for (size_t k = r; k < end;) {  // split where the ring wraps
        const size_t from = (head0 + cap - n0 + k) % cap;
        const size_t rows = std::min(end - k, cap - from);
        copyRows(c.state, from, snap.state, k, rows, S);
        copyRows(c.action, from, snap.action, k, rows, A);
        copyRows(c.reward, from, snap.reward, k, rows, 1);
        copyRows(c.next_state, from, snap.next_state, k, rows, S);
        copyRows(c.terminal, from, snap.terminal, k, rows, 1);
        copyRows(c.achieved_goal, from, snap.achieved_goal, k, rows, G);
        copyRows(c.safe, from, snap.safe, k, rows, 1);
        copyRows(c.actor_id, from, snap.actor_id, k, rows, 1);
        copyRows(c.episode, from, snap.episode, k, rows, 1);
        copyRows(c.step, from, snap.step, k, rows, 1);
        copyRows(c.policy_version, from, snap.policy_version, k, rows, 1);
        for (size_t i = 0; i < rows; ++i) snap.priority[k + i] = prioritized_ ? tree_.get(from + i) : 1.0;
        k += rows;
      }
      r = end;
      max_lock_ms = std::max(max_lock_ms, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    if (cut <= n0 / 2) break;
  }
  if (cut > 0) snap.dropFront(cut, dims_);
  if (extra.size() > kMaxExtraBytes) return invalidArgument(path + ": extra: " + std::to_string(extra.size()) + " bytes, more than 64 MiB");
  h.reserved = static_cast<uint32_t>(extra.size());
  h.count = n0 - cut;
  h.inserted = inserted0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    last_save_max_lock_ms_ = max_lock_ms;
  }

  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return ioError(tmp, "cannot create");
  bool ok;
  {
    FdCloser closer{fd};
    FileWriter w(fd);
    ok = w.write(kMagic, sizeof(kMagic)) && w.write(&h.version, 4) && w.write(&h.state, 4) && w.write(&h.action, 4) &&
         w.write(&h.goal, 4) && w.write(&h.reserved, 4) && w.write(&h.count, 8) && w.write(&h.inserted, 8) &&
         w.write(&h.sampled, 8) && w.write(&h.max_priority, 8) && w.writeVector(snap.state) &&
         w.writeVector(snap.action) && w.writeVector(snap.reward) && w.writeVector(snap.next_state) &&
         w.writeVector(snap.terminal) && w.writeVector(snap.achieved_goal) && w.writeVector(snap.safe) &&
         w.writeVector(snap.actor_id) && w.writeVector(snap.episode) && w.writeVector(snap.step) &&
         w.writeVector(snap.policy_version) && w.writeVector(snap.priority) && (extra.empty() || w.write(extra.data(), extra.size()));
    const uint64_t checksum = w.checksum();
    ok = ok && w.writeRaw(&checksum, sizeof(checksum)) && w.flush() && ::fsync(fd) == 0;
    if (!ok) {
      const Status st = ioError(tmp, "write failed");
      ::unlink(tmp.c_str());
      return st;
    }
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const Status st = ioError(path, "cannot rename " + tmp + " over it");
    ::unlink(tmp.c_str());
    return st;
  }
  // Make the rename itself durable (best effort: some file systems refuse fsync on directories).
  std::string dir = std::filesystem::path(path).parent_path().string();
  if (dir.empty()) dir = ".";
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return Status::Ok();
}

Status ReplayBuffer::load(const std::string& path, std::string* extra) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return notFound(path + ": cannot open: " + errnoText());
    return ioError(path, "cannot open");
  }
  FdCloser closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) return ioError(path, "cannot stat");
  const uint64_t file_bytes = static_cast<uint64_t>(st.st_size);
  if (file_bytes < kHeaderBytes + kChecksumBytes)
    return dataLoss(path + ": truncated: " + std::to_string(file_bytes) + " bytes, smaller than the header");

  FileReader r(fd);
  char magic[sizeof(kMagic)];
  SnapshotHeader h;
  if (!(r.read(magic, sizeof(magic)) && r.read(&h.version, 4) && r.read(&h.state, 4) && r.read(&h.action, 4) &&
        r.read(&h.goal, 4) && r.read(&h.reserved, 4) && r.read(&h.count, 8) && r.read(&h.inserted, 8) &&
        r.read(&h.sampled, 8) && r.read(&h.max_priority, 8)))
    return dataLoss(path + ": cannot read the header");
  if (std::memcmp(magic, kMagic, sizeof(kMagic)) != 0) return dataLoss(path + ": magic: not a Poise replay snapshot");
  if (h.version == 1 && h.reserved != 0) return dataLoss(path + ": reserved: not 0 in a format 1 file (corrupt header)");
  if (h.reserved > kMaxExtraBytes) return dataLoss(path + ": extra: length " + std::to_string(h.reserved) + " too large (corrupt header)");
  if (h.version != kFormatVersion && h.version != 1)
    return invalidArgument(path + ": version: file has " + std::to_string(h.version) + ", this build reads " +
                           std::to_string(kFormatVersion));
  const ReplayDims file_dims{h.state, h.action, h.goal};
  if (!file_dims.validate().ok()) return dataLoss(path + ": dims: invalid in the file (corrupt header)");
  // Size check before allocating anything, so a corrupt count cannot ask for absurd memory.
  const uint64_t row_bytes = rowBytes(file_dims);
  if (file_bytes < kHeaderBytes + kChecksumBytes + h.reserved)
    return dataLoss(path + ": truncated: " + std::to_string(file_bytes) + " bytes, fewer than the header and its extra bytes");
  const uint64_t payload = file_bytes - kHeaderBytes - kChecksumBytes - h.reserved;
  if (h.count > payload / row_bytes || h.count * row_bytes != payload)
    return dataLoss(path + ": truncated or padded: " + std::to_string(file_bytes) + " bytes, " +
                    std::to_string(h.count) + " transitions need " +
                    std::to_string(kHeaderBytes + kChecksumBytes) + " + " + std::to_string(h.count) + " x " +
                    std::to_string(row_bytes));

  Columns snap;
  snap.resizeRows(h.count, file_dims, true);
  const bool read_ok = r.readVector(&snap.state) && r.readVector(&snap.action) && r.readVector(&snap.reward) &&
                       r.readVector(&snap.next_state) && r.readVector(&snap.terminal) &&
                       r.readVector(&snap.achieved_goal) && r.readVector(&snap.safe) &&
                       r.readVector(&snap.actor_id) && r.readVector(&snap.episode) && r.readVector(&snap.step) &&
                       r.readVector(&snap.policy_version) && r.readVector(&snap.priority);
  std::string extra_bytes(h.reserved, '\0');
  const bool extra_ok = h.reserved == 0 || r.read(extra_bytes.data(), extra_bytes.size());
  uint64_t stored = 0;
  if (!read_ok || !extra_ok || !r.readRaw(&stored, sizeof(stored))) return dataLoss(path + ": truncated while reading the rows");
  if (stored != r.checksum()) return dataLoss(path + ": checksum: mismatch, the file is corrupt");

  // A well-formed snapshot of another buffer shape is the caller's mistake, not corruption.
  if (h.state != dims_.state)
    return invalidArgument(path + ": dims.state: file has " + std::to_string(h.state) + ", buffer has " +
                           std::to_string(dims_.state));
  if (h.action != dims_.action)
    return invalidArgument(path + ": dims.action: file has " + std::to_string(h.action) + ", buffer has " +
                           std::to_string(dims_.action));
  if (h.goal != dims_.goal)
    return invalidArgument(path + ": dims.goal: file has " + std::to_string(h.goal) + ", buffer has " +
                           std::to_string(dims_.goal));
  if (h.inserted < h.count) return dataLoss(path + ": inserted: smaller than the number of transitions");
  if (!(std::isfinite(h.max_priority) && h.max_priority > 0.0)) return dataLoss(path + ": max_priority: not > 0");
  for (size_t i = 0; i < h.count; ++i)
    if (!(std::isfinite(snap.priority[i]) && snap.priority[i] > 0.0))
      return dataLoss(path + ": priority[" + std::to_string(i) + "]: not > 0");

  const size_t cap = static_cast<size_t>(config_.capacity);
  size_t n = h.count;
  if (n > cap) {
    const size_t drop = n - cap;
    const size_t S = dims_.state, A = dims_.action, G = dims_.goal;
    eraseFrontRows(snap.state, drop, S);
    eraseFrontRows(snap.action, drop, A);
    eraseFrontRows(snap.reward, drop, 1);
    eraseFrontRows(snap.next_state, drop, S);
    eraseFrontRows(snap.terminal, drop, 1);
    eraseFrontRows(snap.achieved_goal, drop, G);
    eraseFrontRows(snap.safe, drop, 1);
    eraseFrontRows(snap.actor_id, drop, 1);
    eraseFrontRows(snap.episode, drop, 1);
    eraseFrontRows(snap.step, drop, 1);
    eraseFrontRows(snap.policy_version, drop, 1);
    eraseFrontRows(snap.priority, drop, 1);
    n = cap;
    snap.rows = n;
  }
  // The tree and the episode index are rebuilt before taking the lock; swapping them in is O(1).
  SumTree tree;
  if (prioritized_) {
    tree.init(cap);
    for (size_t slot = 0; slot < n; ++slot) tree.set(slot, snap.priority[slot]);
  }
  snap.priority = {};
  EpisodeIndex episodes;
  for (size_t slot = 0; slot < n; ++slot) indexAdd(snap, slot, &episodes);

  std::lock_guard<std::mutex> lock(mutex_);
  columns_ = std::move(snap);
  tree_ = std::move(tree);
  episodes_ = std::move(episodes);
  // Rows 0..n-1 hold the snapshot oldest first, so the ring continues at n.
  size_ = n;
  head_ = n % cap;
  inserted_ = h.inserted;
  ++generation_;
  sampled_ = h.sampled;
  max_priority_ = h.max_priority;
  if (extra) *extra = std::move(extra_bytes);
  return Status::Ok();
}

}  // namespace poise
