// BestPolicyRecord: the best policy a training run has evaluated so far, kept beside the run so a
// run that peaks and then falls back (docs/research/22_paper_td3_shield.md, finding 18: two of three paper_td3 seeds
// collapse after 175k env steps) still hands over its peak as out_dir/policy_best.bin.
//
// Contract:
// - "Better" = a higher success rate at `tolerance` (one of the report's tolerances) on the run's
//   own evaluation trials (train.eval_seed: the selection trials, so a held-out evaluation of the
//   pick stays unbiased); an equal rate with a lower mean final error is better too. The first
//   report offered is always kept.
// - offer() writes policy_best.bin, then best.json (env_steps, updates, tolerance, the success
//   rates, the mean final error, the policy file's FNV-1a checksum), each atomically; it returns
//   whether the offered policy became the best. Nothing is written when it did not.
// - open(resuming = true) reads best.json back, so a resumed run keeps comparing against its own
//   earlier peak. A best.json that does not parse, lacks a field or names another tolerance is an
//   error naming the file and the field. A checksum that no longer matches policy_best.bin means a
//   crash between the two writes (the policy is newer and was better than the record): it is a
//   warning, and the record's score stays the bar. Without best.json the run starts a new record.
// - Not thread-safe; the trainer's learn loop (or the learner's learn thread) owns it.
#pragma once

#include <cstdint>
#include <string>

#include "actor/evaluation.h"
#include "actor/policy.h"

namespace poise {

class BestPolicyRecord {
 public:
  static Result<BestPolicyRecord> open(const std::string& out_dir, double tolerance, bool resuming);

  Result<bool> offer(const Policy& policy, const EvalReport& report, int64_t env_steps, uint64_t updates);

  bool empty() const { return env_steps_ < 0; }
  int64_t envSteps() const { return env_steps_; }  // -1 while empty
  double success() const { return success_; }      // at tolerance()
  double meanFinalError() const { return mean_final_error_; }
  double tolerance() const { return tolerance_; }
  std::string policyPath() const { return out_dir_ + "/policy_best.bin"; }
  std::string recordPath() const { return out_dir_ + "/best.json"; }

 private:
  std::string out_dir_;
  double tolerance_ = 0.01;
  int64_t env_steps_ = -1;
  double success_ = 0.0, mean_final_error_ = 0.0;
};

}  // namespace poise
