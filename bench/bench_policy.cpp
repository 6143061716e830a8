// Benchmarks of the exported policy's Eigen forward pass, random float32-valued weights (as every
// policy exported from a LibTorch float32 network has): single-state act() for
// the paper actor (52 -> Linear 400 BN CReLU -> Linear 300 BN CReLU -> Linear 13 Tanh Scale) and the
// fast actor (52 -> 256 ReLU -> 256 ReLU -> 13 Tanh Scale), the same shape as a residual policy on
// the guarded layout (187 inputs, plus its base step), and actBatch() over 256 states; and one
// control step of the shipped paper-network policy on the default robot, raw and through the shield.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "actor/policy.h"
#include "actor/safety_shield.h"
#include "common/environment.h"
#include "common/rng.h"

namespace {

constexpr int kState = 52;
constexpr int kAction = 13;

Eigen::VectorXd uniformVector(poise::Rng& rng, int n, double lo, double hi) {
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = rng.uniform(lo, hi);
  return v;
}

poise::Layer linear(poise::Rng& rng, int in, int out) {
  const double b = 1.0 / std::sqrt(static_cast<double>(in));
  Eigen::MatrixXd w(out, in);
  for (int c = 0; c < in; ++c)
    for (int r = 0; r < out; ++r) w(r, c) = static_cast<float>(rng.uniform(-b, b));
  return poise::Layer::linear(std::move(w), uniformVector(rng, out, -b, b));
}

poise::Layer batchNorm(poise::Rng& rng, int n) {
  return poise::Layer::batchNorm(uniformVector(rng, n, -0.5, 0.5), uniformVector(rng, n, 0.1, 2.0),
                                 uniformVector(rng, n, 0.5, 1.5), uniformVector(rng, n, -0.2, 0.2));
}

poise::Policy build(std::vector<poise::Layer> layers, poise::PolicyMeta m = {}) {
  if (m.state_size == 0) m.state_size = kState;
  m.action_size = kAction;
  m.action_bound = 0.05;
  auto p = poise::Policy::fromLayers(m, std::move(layers));
  if (!p.ok()) {
    std::fprintf(stderr, "%s\n", p.status().message().c_str());
    std::exit(2);
  }
  return std::move(p).value();
}

const poise::Policy& paperActor() {
  static const poise::Policy p = [] {
    poise::Rng rng(1);
    std::vector<poise::Layer> l;
    l.push_back(linear(rng, kState, 400));
    l.push_back(batchNorm(rng, 400));
    l.push_back(poise::Layer::crelu());
    l.push_back(linear(rng, 800, 300));
    l.push_back(batchNorm(rng, 300));
    l.push_back(poise::Layer::crelu());
    l.push_back(linear(rng, 600, kAction));
    l.push_back(poise::Layer::tanh());
    l.push_back(poise::Layer::scaleBy(Eigen::VectorXd::Constant(kAction, 0.05)));
    return build(std::move(l));
  }();
  return p;
}

// The fast actor's layers: S -> 256 ReLU -> 256 ReLU -> 13 Tanh Scale(bound).
std::vector<poise::Layer> fastLayers(poise::Rng& rng, int S, double bound) {
  std::vector<poise::Layer> l;
  l.push_back(linear(rng, S, 256));
  l.push_back(poise::Layer::relu());
  l.push_back(linear(rng, 256, 256));
  l.push_back(poise::Layer::relu());
  l.push_back(linear(rng, 256, kAction));
  l.push_back(poise::Layer::tanh());
  l.push_back(poise::Layer::scaleBy(Eigen::VectorXd::Constant(kAction, bound)));
  return l;
}

const poise::Policy& fastActor() {
  static const poise::Policy p = [] {
    poise::Rng rng(2);
    return build(fastLayers(rng, kState, 0.05));
  }();
  return p;
}

// The shipped residual policy's shape: the fast actor on the guarded layout (13 * 13 + 18 = 187
// values), whose action adds the classical base step (actor/dls_baseline.h: the hand step, the CoM
// step, the joint-limit step and the collision damper) to the network's, with its composition: the
// ramp on the summed step and the sum clipped to the ramp's cap.
const poise::Policy& residualActor() {
  static const poise::Policy p = [] {
    poise::Rng rng(5);
    const int S = 13 * kAction + 18;
    std::vector<poise::Layer> l = fastLayers(rng, S, 0.005);
    poise::PolicyMeta m;
    m.state_size = S;
    m.state_layout = "guarded";
    m.residual = "dls";
    m.residual_speed = 0.5;
    m.residual_ramp_steps = 20;
    m.residual_limit_gain = 0.75;
    m.residual_ramp_on_sum = true;
    m.residual_clip_to_ramp = true;
    return build(std::move(l), m);
  }();
  return p;
}

// Cycles through a few states so branch predictors and the sparse kernels see varied inputs.
void actSingle(benchmark::State& state, const poise::Policy& p) {
  poise::Rng rng(3);
  std::vector<Eigen::VectorXd> xs;
  for (int i = 0; i < 64; ++i) xs.push_back(uniformVector(rng, p.stateSize(), -1, 1));
  poise::Policy::Workspace ws;
  Eigen::VectorXd a(kAction);
  size_t i = 0;
  for (auto _ : state) {
    p.act(xs[i++ & 63], a, ws);
    benchmark::DoNotOptimize(a.data());
    benchmark::ClobberMemory();
  }
}

void actBatch(benchmark::State& state, const poise::Policy& p) {
  poise::Rng rng(4);
  const int batch = static_cast<int>(state.range(0));
  Eigen::MatrixXd xs(batch, kState);
  for (int c = 0; c < kState; ++c)
    for (int r = 0; r < batch; ++r) xs(r, c) = rng.uniform(-1, 1);
  for (auto _ : state) {
    Eigen::MatrixXd a = p.actBatch(xs);
    benchmark::DoNotOptimize(a.data());
  }
  state.SetItemsProcessed(state.iterations() * batch);
}

void BM_ActPaper(benchmark::State& s) { actSingle(s, paperActor()); }
void BM_ActFast(benchmark::State& s) { actSingle(s, fastActor()); }
void BM_ActResidual(benchmark::State& s) { actSingle(s, residualActor()); }
void BM_ActBatchPaper(benchmark::State& s) { actBatch(s, paperActor()); }
void BM_ActBatchFast(benchmark::State& s) { actBatch(s, fastActor()); }

// One control step of the shipped paper-network policy (models/poise_paper_td3_policy.bin) on the
// default robot, raw (act + step) and through the safety shield (act + filter + step): what the
// shield, which previews each candidate and a way to stop after it, costs a controller per step.
// Episodes (seed 7, the held-out trials) restart outside the timing.
void controlStep(benchmark::State& state, bool shielded) {
  auto model = poise::loadRobotModel(poise::defaultRobotConfigPath());
  if (!model.ok()) return state.SkipWithError(model.status().message().c_str());
  auto policy = poise::loadPolicy(poise::modelsDir() + "/poise_paper_td3_policy.bin", (*model)->fingerprint);
  if (!policy.ok()) return state.SkipWithError(policy.status().message().c_str());
  poise::EnvConfig cfg;
  cfg.state = policy->meta().state_layout;
  cfg.seed = 7;
  auto env = poise::ReachEnv::create(*model, cfg);
  if (!env.ok() || !env->reset().ok()) return state.SkipWithError("environment reset failed");
  poise::SafetyShield shield;
  poise::Policy::Workspace ws;
  Eigen::VectorXd a(env->actionSize());
  for (auto _ : state) {
    policy->act(env->state(), a, ws);
    if (shielded) shield.filter(*env, a);
    const poise::StepResult r = env->step(a);
    benchmark::DoNotOptimize(r);
    if (r.done || r.truncated) {
      state.PauseTiming();
      (void)env->reset();
      state.ResumeTiming();
    }
  }
  if (shielded) state.counters["changed_per_step"] = static_cast<double>(shield.interventions()) / state.iterations();
}
void BM_ControlStepPaperTd3(benchmark::State& s) { controlStep(s, false); }
void BM_ControlStepPaperTd3Shielded(benchmark::State& s) { controlStep(s, true); }

BENCHMARK(BM_ActPaper)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ActFast)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ActResidual)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ActBatchPaper)->Arg(256)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ActBatchFast)->Arg(256)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ControlStepPaperTd3)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ControlStepPaperTd3Shielded)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
