// Learner update rate (one critic + actor update with soft target updates) for the paper preset's
// networks at batch 64 and 256, OpenBLAS, with one LibTorch thread (the service's learner beside
// actors) and with two (this machine's cores, the learner alone); and the fast preset's networks.
// Arguments: batch size, LibTorch threads.
#include <benchmark/benchmark.h>

#include "learner/agent.h"

namespace {

poise::SampleBatch batchOf(int B, int S, int A) {
  poise::SampleBatch b;
  poise::Rng rng(1);
  b.size = B;
  auto fill = [&](std::vector<float>& v, size_t n) {
    v.resize(n);
    for (float& x : v) x = static_cast<float>(rng.uniform(-1, 1));
  };
  fill(b.state, B * S);
  fill(b.next_state, B * S);
  fill(b.action, B * A);
  fill(b.reward, B);
  b.terminal.assign(B, 0.0f);
  b.weight.assign(B, 1.0f);
  return b;
}

void runUpdates(benchmark::State& state, poise::LearnerConfig c, int S) {
  poise::tuneMallocForTraining();
  torch::set_num_threads(static_cast<int>(state.range(1)));
  c.batch_size = static_cast<int>(state.range(0));
  poise::Agent agent(S, 13, 0.05, c);
  const poise::SampleBatch b = batchOf(c.batch_size, S, 13);
  for (auto _ : state) benchmark::DoNotOptimize(agent.update(b).critic_loss);
  state.counters["updates_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.SetLabel("blas=" + poise::loadedBlas());
}

void BM_PaperUpdate(benchmark::State& state) { runUpdates(state, poise::LearnerConfig{}, 20); }
BENCHMARK(BM_PaperUpdate)->ArgsProduct({{64, 256}, {1, 2}})->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_FastUpdate(benchmark::State& state) {
  poise::LearnerConfig c;
  c.hidden = "256,256";
  c.activation = "relu";
  c.batch_norm = false;
  c.twin_critics = true;
  c.policy_delay = 2;
  c.target_noise = 0.2;
  runUpdates(state, c, 52);
}
BENCHMARK(BM_FastUpdate)->ArgsProduct({{64, 256}, {1, 2}})->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
