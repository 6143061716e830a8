#include "replay/rate_limiter.h"

#include <cmath>

namespace poise {

void RateLimiterConfig::bind(ConfigBinder& b, const std::string& p) {
  b.bind(p + "min_size", &min_size);
  b.bind(p + "samples_per_insert", &samples_per_insert);
  b.bind(p + "tolerance_inserts", &tolerance_inserts);
}

Status RateLimiterConfig::validate() const {
  if (min_size < 1) return invalidArgument("rate.min_size: must be >= 1");
  if (!std::isfinite(samples_per_insert)) return invalidArgument("rate.samples_per_insert: must be finite");
  if (samples_per_insert > 0 && !(tolerance_inserts >= 1))
    return invalidArgument("rate.tolerance_inserts: must be >= 1 when rate.samples_per_insert > 0");
  return Status::Ok();
}

RateLimiter::RateLimiter(RateLimiterConfig config) : config_(config) {}

bool RateLimiter::canInsertLocked() const {
  if (config_.samples_per_insert <= 0 || inserts_open_) return true;
  if (static_cast<int64_t>(stats_.inserted) < config_.min_size) return true;
  const double r = config_.samples_per_insert;
  const double diff = static_cast<double>(stats_.inserted) * r - static_cast<double>(stats_.sampled);
  return diff <= static_cast<double>(config_.min_size) * r + config_.tolerance_inserts * r;
}

bool RateLimiter::canSampleLocked(int64_t rows) const {
  if (static_cast<int64_t>(stats_.inserted) < config_.min_size) return false;
  if (config_.samples_per_insert <= 0) return true;
  if (!canInsertLocked()) return true;  // actors are held back: the learner must be let through
  const double r = config_.samples_per_insert;
  const double diff = static_cast<double>(stats_.inserted) * r - static_cast<double>(stats_.sampled);
  return diff - static_cast<double>(rows) >= static_cast<double>(config_.min_size) * r - config_.tolerance_inserts * r;
}

bool RateLimiter::ratioActive() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return config_.samples_per_insert > 0 && !inserts_open_ && static_cast<int64_t>(stats_.inserted) >= config_.min_size;
}

bool RateLimiter::canInsert() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return canInsertLocked();
}

bool RateLimiter::canSample(int64_t rows) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return canSampleLocked(rows);
}

Status RateLimiter::awaitInsert(std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (cancelled_) return Status(StatusCode::kCancelled, "rate limiter cancelled");
  if (canInsertLocked()) return Status::Ok();
  ++stats_.insert_waits;
  const auto t0 = std::chrono::steady_clock::now();
  const bool ok = changed_.wait_for(lock, timeout, [&] { return cancelled_ || canInsertLocked(); });
  stats_.insert_wait_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (cancelled_) return Status(StatusCode::kCancelled, "rate limiter cancelled");
  if (!ok) {
    ++stats_.insert_timeouts;
    return Status(StatusCode::kDeadlineExceeded, "rate limiter: inserts are ahead of the samples-per-insert ratio");
  }
  return Status::Ok();
}

Status RateLimiter::awaitSample(int64_t rows, std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (cancelled_) return Status(StatusCode::kCancelled, "rate limiter cancelled");
  if (canSampleLocked(rows)) return Status::Ok();
  ++stats_.sample_waits;
  const auto t0 = std::chrono::steady_clock::now();
  const bool ok = changed_.wait_for(lock, timeout, [&] { return cancelled_ || canSampleLocked(rows); });
  stats_.sample_wait_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (cancelled_) return Status(StatusCode::kCancelled, "rate limiter cancelled");
  if (!ok) {
    ++stats_.sample_timeouts;
    const bool warming = static_cast<int64_t>(stats_.inserted) < config_.min_size;
    return Status(StatusCode::kDeadlineExceeded,
                  warming ? "rate limiter: " + std::to_string(stats_.inserted) + " rows inserted, fewer than rate.min_size " +
                                std::to_string(config_.min_size)
                          : std::string("rate limiter: samples are ahead of the samples-per-insert ratio"));
  }
  return Status::Ok();
}

void RateLimiter::inserted(int64_t rows) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.inserted += static_cast<uint64_t>(rows);
    ++changes_;
  }
  changed_.notify_all();
}

void RateLimiter::sampled(int64_t rows) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.sampled += static_cast<uint64_t>(rows);
    ++changes_;
  }
  changed_.notify_all();
}

void RateLimiter::restore(uint64_t inserted_rows, uint64_t sampled_rows) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.inserted = inserted_rows;
    stats_.sampled = sampled_rows;
    ++changes_;
  }
  changed_.notify_all();
}

void RateLimiter::cancel() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    cancelled_ = true;
    ++changes_;
  }
  changed_.notify_all();
}

void RateLimiter::openInserts() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    inserts_open_ = true;
    ++changes_;
  }
  changed_.notify_all();
}

void RateLimiter::notifyChange() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++changes_;
  }
  changed_.notify_all();
}

uint64_t RateLimiter::changes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return changes_;
}

uint64_t RateLimiter::awaitChange(uint64_t seen, std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait_for(lock, timeout, [&] { return changes_ != seen || cancelled_; });
  return changes_;
}

RateLimiterStats RateLimiter::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

}  // namespace poise
