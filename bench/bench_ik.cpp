// IK solver in-process: solve time per query on random reachable goals of the default robot
// (right hand, 1 mm), refinement only and shipped policy + refinement. Success counters are
// reported next to the times, since a fast wrong answer is no answer.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "deploy/ik_solver.h"

namespace {

struct Query {
  Eigen::VectorXd q0;
  Eigen::Vector3d goal;
};

std::vector<Query> queries(const poise::RobotModelPtr& m) {
  poise::EnvConfig c;
  c.seed = 4242;
  poise::ReachEnv env(m, c);
  std::vector<Query> out;
  for (int i = 0; i < 200; ++i) {
    if (!env.reset().ok()) break;
    out.push_back({env.q(), env.goal()});
  }
  return out;
}

void runSolver(benchmark::State& state, bool with_policy) {
  auto model = *poise::loadRobotModel(poise::defaultRobotConfigPath());
  std::vector<poise::Policy> policies;
  const std::string path = poise::modelsDir() + "/poise_fast_policy.bin";
  if (with_policy) {
    auto p = poise::loadPolicy(path, model->fingerprint);
    if (!p.ok()) {
      state.SkipWithError(p.status().message().c_str());
      return;
    }
    policies.push_back(std::move(p).value());
  }
  auto solver = std::move(poise::IkSolver::create(model, poise::EnvConfig{}, std::move(policies))).value();
  const std::vector<Query> qs = queries(model);
  poise::IkOptions opt;
  opt.return_trajectory = false;
  size_t i = 0;
  double reached = 0, solved = 0;
  for (auto _ : state) {
    const Query& q = qs[i++ % qs.size()];
    auto sol = solver->solve("right", q.q0, q.goal, opt);
    solved += 1;
    reached += sol.ok() && sol->status == poise::IkStatus::kReached;
  }
  state.counters["reached_1mm"] = reached / solved;
}

void BM_IkRefineOnly(benchmark::State& s) { runSolver(s, false); }
void BM_IkPolicyThenRefine(benchmark::State& s) { runSolver(s, true); }
BENCHMARK(BM_IkRefineOnly)->Unit(benchmark::kMicrosecond)->Iterations(200);
BENCHMARK(BM_IkPolicyThenRefine)->Unit(benchmark::kMicrosecond)->Iterations(200);

}  // namespace

BENCHMARK_MAIN();
