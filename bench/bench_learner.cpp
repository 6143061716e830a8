// Learner update rate (one critic + actor update with soft target updates) for the paper preset's
// networks at batch 64 and 256, OpenBLAS, with one LibTorch thread (the service's learner beside
// actors) and with two (this machine's cores, the learner alone); and the fast preset's networks.
// Arguments: batch size, LibTorch threads.
// Each update also reports `gflop_per_s`: the multiply-adds of its linear layers (counted from the
// network shapes below, x2 flops) times the update rate. BM_PaperLayerGemm measures what one
// float32 GEMM of the paper critic's widest layer reaches on this CPU, for comparison: an update
// rate whose linear-layer flops exceed that rate cannot be had by tuning the update.
#include <benchmark/benchmark.h>

#include <torch/torch.h>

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

// Multiply-adds per sample of one network's linear layers: input -> hidden widths -> output, with
// CReLU doubling each hidden layer's output and the critic's action joining at its second layer.
double networkMacs(const poise::LearnerConfig& c, int in, int out, int joins_at_second) {
  const std::vector<int> widths = *poise::parseWidths(c.hidden);
  const int k = c.activation == "crelu" ? 2 : 1;
  double macs = 0.0;
  int width = in;
  for (size_t i = 0; i < widths.size(); ++i) {
    macs += static_cast<double>(width + (i == 1 ? joins_at_second : 0)) * widths[i];
    width = k * widths[i];
  }
  return macs + static_cast<double>(width) * out;
}

// Flops per sample of one update: target actor and target critic(s) forward; critic(s) forward
// and backward (backward ~2x forward: input and weight gradients); the actor's update (actor
// forward + backward, one critic forward + its input gradients only: Agent::update skips the
// critic's weight gradients there) every policy_delay updates.
double updateFlopsPerSample(const poise::LearnerConfig& c, int S, int A) {
  const double actor = networkMacs(c, S, A, 0), critic = networkMacs(c, S, 1, A);
  const int critics = c.twin_critics ? 2 : 1;
  const double macs = actor + critics * critic + critics * 3 * critic + (3 * actor + 2 * critic) / c.policy_delay;
  return 2.0 * macs;
}

void runUpdates(benchmark::State& state, poise::LearnerConfig c, int S) {
  poise::tuneMallocForTraining();
  torch::set_num_threads(static_cast<int>(state.range(1)));
  c.batch_size = static_cast<int>(state.range(0));
  poise::Agent agent(S, 13, 0.05, c);
  const poise::SampleBatch b = batchOf(c.batch_size, S, 13);
  for (auto _ : state) benchmark::DoNotOptimize(agent.update(b).critic_loss);
  state.counters["updates_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["gflop_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * updateFlopsPerSample(c, S, 13) * c.batch_size * 1e-9, benchmark::Counter::kIsRate);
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

// The paper critic's widest layer: [batch x (800 + 13)] x [(800 + 13) x 300], float32, forward only.
void BM_PaperLayerGemm(benchmark::State& state) {
  torch::set_num_threads(static_cast<int>(state.range(1)));
  const int64_t B = state.range(0);
  torch::manual_seed(1);
  const torch::Tensor x = torch::randn({B, 813}), w = torch::randn({813, 300});
  for (auto _ : state) benchmark::DoNotOptimize(torch::mm(x, w).data_ptr<float>());
  state.counters["gflop_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * 2.0 * B * 813 * 300 * 1e-9, benchmark::Counter::kIsRate);
  state.SetLabel("blas=" + poise::loadedBlas());
}
BENCHMARK(BM_PaperLayerGemm)->ArgsProduct({{64, 256}, {1, 2}})->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
