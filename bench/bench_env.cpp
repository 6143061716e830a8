// Benchmarks of the environment's hot path on the default robot: one step (clip, integrate, FK,
// dynamic ZMP, self-collision, reward, state) and its parts.
#include <benchmark/benchmark.h>

#include "common/environment.h"
#include "common/kinematics.h"
#include "common/self_collision.h"

namespace {

poise::RobotModelPtr model() {
  static poise::RobotModelPtr m = [] {
    auto r = poise::loadRobotModel(poise::defaultRobotConfigPath());
    if (!r.ok()) {
      std::fprintf(stderr, "%s\n", r.status().message().c_str());
      std::exit(2);
    }
    return *r;
  }();
  return m;
}

// One step in a state layout: 0 extended (the IK warm start policy's), 1 guarded (the fast preset's).
void BM_EnvStep(benchmark::State& state) {
  poise::EnvConfig cfg;
  const char* layouts[] = {"extended", "guarded"};
  cfg.state = layouts[state.range(0)];
  state.SetLabel(cfg.state);
  poise::ReachEnv env(model(), cfg);
  if (!env.reset().ok()) state.SkipWithError("reset failed");
  Eigen::VectorXd action(env.actionSize());
  poise::Rng rng(7);
  for (auto _ : state) {
    for (int a = 0; a < action.size(); ++a) action[a] = rng.uniform(-0.05, 0.05);
    const poise::StepResult r = env.step(action);
    benchmark::DoNotOptimize(r);
    if (r.done || r.truncated) {
      state.PauseTiming();
      (void)env.reset();
      state.ResumeTiming();
    }
  }
}
BENCHMARK(BM_EnvStep)->DenseRange(0, 1);

void BM_ForwardKinematics(benchmark::State& state) {
  poise::KinematicsData data(*model());
  Eigen::VectorXd q = model()->q_nominal;
  for (auto _ : state) {
    q[model()->actuated[0]] += 1e-6;
    poise::forwardKinematics(*model(), data, q);
    benchmark::DoNotOptimize(data.com_W);
  }
}
BENCHMARK(BM_ForwardKinematics);

void BM_CollisionFree(benchmark::State& state) {
  poise::KinematicsData data(*model());
  poise::forwardKinematics(*model(), data, model()->q_nominal);
  for (auto _ : state) benchmark::DoNotOptimize(poise::collisionFree(*model(), data, model()->dynamic_collision_pairs));
}
BENCHMARK(BM_CollisionFree);

void BM_HandJacobian(benchmark::State& state) {
  poise::KinematicsData data(*model());
  poise::forwardKinematics(*model(), data, model()->q_nominal);
  Eigen::MatrixXd J(3, model()->numActuated());
  for (auto _ : state) {
    poise::endEffectorJacobian(*model(), data, 0, J);
    benchmark::DoNotOptimize(J.data());
  }
}
BENCHMARK(BM_HandJacobian);

}  // namespace

BENCHMARK_MAIN();
