// The experience types every layer shares: the dimensions of a transition row, one transition as
// an actor produced it (a view into the caller's memory), and a sampled batch. The replay buffer
// stores and samples them (replay/replay_buffer.h), the DDS converter carries them
// (proto/wire_convert.h), the learner trains on them. Plain values: no locking, no I/O.
#pragma once

#include <cstdint>
#include <vector>

#include "common/status.h"

namespace poise {

struct ReplayDims {
  int state = 0, action = 0, goal = 0;  // floats per row; goal may be 0 (no hindsight)
  // Errors name the field, e.g. "replay.dims.state: must be > 0".
  Status validate() const;
  bool operator==(const ReplayDims&) const = default;
};

// One transition as the actor produced it: pointers into the caller's memory, copied on insert.
struct TransitionView {
  const float* state = nullptr;         // dims.state floats
  const float* action = nullptr;        // dims.action floats
  float reward = 0.0f;
  const float* next_state = nullptr;    // dims.state floats
  bool terminal = false;
  const float* achieved_goal = nullptr; // goal-space point reached after this step (dims.goal floats; may be null when goal == 0)
  bool safe = true;                     // step was stable and collision-free (the reward relabeler needs it)
  uint32_t actor_id = 0;
  uint64_t episode = 0;
  uint32_t step = 0;
  uint64_t policy_version = 0;
};

// A batch, row-major, ready for torch::from_blob. The vectors are resized, not reallocated, when the
// same batch object is reused with the same batch size.
struct SampleBatch {
  int size = 0;
  std::vector<float> state, action, reward, next_state, terminal, weight;  // weight: importance weights (1 for uniform)
  std::vector<uint64_t> key;             // per row, for updatePriorities (stale keys after eviction are ignored)
  std::vector<uint64_t> policy_version;  // per row, the policy that collected it
  std::vector<uint8_t> relabeled;        // per row, 1 when hindsight replaced the goal
  std::vector<float> hindsight_goal;     // size x dims.goal, the new goal of relabeled rows (0 elsewhere)
  std::vector<uint8_t> safe;             // per row, TransitionView::safe

  void clear();
};

}  // namespace poise
