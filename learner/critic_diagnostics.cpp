#include "learner/critic_diagnostics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace poise {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Nearest-rank quantile of a copy (the reservoir stays in arrival order for sampling).
double quantile(std::vector<double> v, double p) {
  if (v.empty()) return kNaN;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(std::floor(p * static_cast<double>(v.size() - 1) + 0.5)));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

}  // namespace

std::string CriticSummary::csvRow() const {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%.6g,%.6g,%.6g,%.6g,%.6g,%.6g", q_mean, q_p01, q_p99, critic_loss_median, targets_out_of_range,
                actions_near_bound);
  return buf;
}

CriticDiagnostics::CriticDiagnostics(uint64_t seed, size_t reservoir) : capacity_(std::max<size_t>(reservoir, 1)), rng_(seed) {}

void CriticDiagnostics::offer(std::vector<double>& reservoir, uint64_t& seen, double value) {
  ++seen;
  if (reservoir.size() < capacity_) {
    reservoir.push_back(value);
    return;
  }
  const uint64_t j = rng_.below(seen);
  if (j < capacity_) reservoir[j] = value;
}

void CriticDiagnostics::add(double critic_loss, const std::vector<float>& q_values, int targets_out_of_range,
                            int actions_near_bound, int actions_counted) {
  offer(loss_sample_, loss_seen_, critic_loss);
  for (float q : q_values) {
    q_sum_ += q;
    offer(q_sample_, q_seen_, q);
  }
  targets_ += static_cast<int64_t>(q_values.size());
  targets_out_ += targets_out_of_range;
  actions_ += actions_counted;
  actions_near_ += actions_near_bound;
}

CriticSummary CriticDiagnostics::summary() const {
  CriticSummary s;
  s.updates = static_cast<int64_t>(loss_seen_);
  s.q_mean = q_seen_ ? q_sum_ / static_cast<double>(q_seen_) : kNaN;
  s.q_p01 = quantile(q_sample_, 0.01);
  s.q_p99 = quantile(q_sample_, 0.99);
  s.critic_loss_median = quantile(loss_sample_, 0.5);
  s.targets_out_of_range = targets_ ? static_cast<double>(targets_out_) / static_cast<double>(targets_) : kNaN;
  s.actions_near_bound = actions_ ? static_cast<double>(actions_near_) / static_cast<double>(actions_) : kNaN;
  return s;
}

void CriticDiagnostics::reset() {
  q_sample_.clear();
  loss_sample_.clear();
  q_seen_ = loss_seen_ = 0;
  q_sum_ = 0.0;
  targets_ = targets_out_ = actions_ = actions_near_ = 0;
}

}  // namespace poise
