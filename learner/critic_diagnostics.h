// CriticDiagnostics: the figures that show a critic's collapse as it starts, accumulated over the
// updates between two evaluations (docs/research/28_critic_stability.md): mean Q and its 1st / 99th
// percentile, the median critic loss, the share of TD targets outside the feasible return range
// (ReachEnv::valueRange, before any learner.target_clip) and the share of the actor's action
// entries within 5% of the action bound.
//
// Contract: add() takes one update's figures; summary() describes everything added since the
// last reset(). Percentiles and the median come from fixed-size uniform reservoirs (Algorithm R,
// seeded), so memory is bounded over any interval and a run's figures are reproducible. A share
// with nothing counted is NaN. LibTorch-free; not thread-safe (the learn thread owns it).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/rng.h"

namespace poise {

struct CriticSummary {
  int64_t updates = 0;
  double q_mean = 0.0, q_p01 = 0.0, q_p99 = 0.0;
  double critic_loss_median = 0.0;
  double targets_out_of_range = 0.0;  // share of TD targets, [0, 1]
  double actions_near_bound = 0.0;    // share of actor action entries, [0, 1]
  // The evals.csv columns, in this order.
  static const char* csvHeader() {
    return "q_mean,q_p01,q_p99,critic_loss_median,targets_out_of_range,actions_near_bound";
  }
  std::string csvRow() const;
};

class CriticDiagnostics {
 public:
  explicit CriticDiagnostics(uint64_t seed = 1, size_t reservoir = size_t{1} << 16);
  void add(double critic_loss, const std::vector<float>& q_values, int targets_out_of_range, int actions_near_bound,
           int actions_counted);
  CriticSummary summary() const;
  void reset();

 private:
  void offer(std::vector<double>& reservoir, uint64_t& seen, double value);
  size_t capacity_;
  Rng rng_;
  std::vector<double> q_sample_, loss_sample_;
  uint64_t q_seen_ = 0, loss_seen_ = 0;
  double q_sum_ = 0.0;
  int64_t targets_ = 0, targets_out_ = 0, actions_ = 0, actions_near_ = 0;
};

}  // namespace poise
