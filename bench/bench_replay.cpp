// Benchmarks of the replay buffer at the paper's row shape (state 52, action 13, goal 3) with 1e5
// live transitions: insert (steady state, evicting), sample of 256 (uniform, prioritized, with
// hindsight), priority update of 256, and a snapshot save/load. Arg 0 = uniform, 1 = prioritized.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

#include "replay/replay_buffer.h"

namespace {

constexpr poise::ReplayDims kDims{52, 13, 3};
constexpr int kItems = 100000;
constexpr int kBatch = 256;
constexpr int kEpisodeSteps = 150;

// Rows from 8 interleaved actors with 150-step episodes, as the learner would see them.
struct RowSource {
  std::vector<float> state, action, next_state, goal;
  poise::Rng rng{3};
  uint64_t n = 0;
  RowSource() : state(kDims.state), action(kDims.action), next_state(kDims.state), goal(kDims.goal) {
    for (auto* v : {&state, &action, &next_state, &goal})
      for (float& x : *v) x = static_cast<float>(rng.uniform(-1.0, 1.0));
  }
  poise::TransitionView next() {
    poise::TransitionView t;
    t.state = state.data();
    t.action = action.data();
    t.next_state = next_state.data();
    t.achieved_goal = goal.data();
    t.reward = static_cast<float>(n % 17);
    t.actor_id = static_cast<uint32_t>(n % 8);
    const uint64_t actor_row = n / 8;
    t.episode = actor_row / kEpisodeSteps;
    t.step = static_cast<uint32_t>(actor_row % kEpisodeSteps);
    t.terminal = t.step == kEpisodeSteps - 1;
    t.policy_version = n / 1000;
    ++n;
    return t;
  }
};

void relabelGoal(float* state, float* next_state, float* reward, float* terminal, const float* goal, bool safe) {
  for (int i = 0; i < 3; ++i) state[i] = next_state[i] = goal[i];
  *reward = safe ? -1.0f : -20.0f;
  *terminal = 0.0f;
}

std::unique_ptr<poise::ReplayBuffer> filledBuffer(bool prioritized, double her_fraction = 0.0) {
  poise::ReplayConfig c;
  c.capacity = kItems;
  c.sampler = prioritized ? "prioritized" : "uniform";
  c.her_fraction = her_fraction;
  auto b = std::make_unique<poise::ReplayBuffer>(kDims, c, her_fraction > 0 ? relabelGoal : poise::GoalRelabeler{});
  RowSource rows;
  for (int i = 0; i < kItems; ++i) b->insert(rows.next());
  return b;
}

void BM_Insert(benchmark::State& state) {
  auto b = filledBuffer(state.range(0) == 1);
  RowSource rows;
  for (auto _ : state) b->insert(rows.next());
  state.SetItemsProcessed(state.iterations());
  state.SetLabel(state.range(0) ? "prioritized, full (evicting)" : "uniform, full (evicting)");
}
BENCHMARK(BM_Insert)->Arg(0)->Arg(1);

void BM_Sample256(benchmark::State& state) {
  auto b = filledBuffer(state.range(0) == 1);
  poise::SampleBatch batch;
  for (auto _ : state) {
    benchmark::DoNotOptimize(b->sample(kBatch, &batch));
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
  state.SetLabel(state.range(0) ? "prioritized" : "uniform");
}
BENCHMARK(BM_Sample256)->Arg(0)->Arg(1);

void BM_Sample256Hindsight(benchmark::State& state) {
  auto b = filledBuffer(state.range(0) == 1, 0.8);
  poise::SampleBatch batch;
  for (auto _ : state) {
    benchmark::DoNotOptimize(b->sample(kBatch, &batch));
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
  state.SetLabel(state.range(0) ? "prioritized, her 0.8" : "uniform, her 0.8");
}
BENCHMARK(BM_Sample256Hindsight)->Arg(0)->Arg(1);

void BM_UpdatePriorities256(benchmark::State& state) {
  auto b = filledBuffer(true);
  poise::SampleBatch batch;
  b->sample(kBatch, &batch);
  std::vector<float> td(kBatch);
  poise::Rng rng(5);
  for (float& x : td) x = static_cast<float>(rng.uniform(-2.0, 2.0));
  for (auto _ : state) b->updatePriorities(batch.key, td);
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_UpdatePriorities256);

void BM_SaveLoad(benchmark::State& state) {
  auto b = filledBuffer(true);
  const std::string path = (std::filesystem::temp_directory_path() / "poise_bench_replay.bin").string();
  double max_lock_ms = 0;
  for (auto _ : state) {
    if (!b->save(path).ok() || !b->load(path).ok()) state.SkipWithError("save/load failed");
    max_lock_ms = std::max(max_lock_ms, b->lastSaveMaxLockMs());
  }
  state.SetBytesProcessed(state.iterations() * static_cast<int64_t>(std::filesystem::file_size(path)) * 2);
  // The longest inserts and samples waited for the snapshot copy (it copies in chunks).
  state.counters["save_max_lock_ms"] = max_lock_ms;
  std::filesystem::remove(path);
}
BENCHMARK(BM_SaveLoad)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
