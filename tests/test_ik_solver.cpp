// IK solver properties: on random reachable goals it reaches 1 mm on nearly all; every returned
// trajectory, replayed through a fresh environment, is stable, collision-free, within the joint
// limits and per-step bound, ends where the solver says and at rest (the stop is safe, whatever the
// status); the policy alone returns safe motions too; bad queries name the field.
#include <chrono>
#include <filesystem>
#include <thread>

#include "common/self_collision.h"
#include "ik/ik_solver.h"
#include "tests/test_support.h"

namespace poise {
namespace {

std::unique_ptr<IkSolver> solverWith(bool with_policy) {
  std::vector<Policy> policies;
  const std::string path = std::string(POISE_MODELS_DIR) + "/poise_fast_policy.bin";
  if (with_policy && std::filesystem::exists(path)) {
    auto p = loadPolicy(path, test::defaultRobot()->fingerprint);
    EXPECT_TRUE(p.ok()) << p.status().message();
    if (p.ok()) policies.push_back(std::move(p).value());
  }
  auto s = IkSolver::create(test::defaultRobot(), EnvConfig{}, std::move(policies));
  EXPECT_TRUE(s.ok()) << s.status().message();
  return std::move(s).value();
}

// Replays a trajectory in a fresh environment and checks every step.
void expectTrajectorySafe(const IkSolver& solver, const Eigen::VectorXd& q_start, const Eigen::Vector3d& goal, const IkSolution& sol) {
  EnvConfig cfg;
  cfg.max_steps = 100000;
  ReachEnv env(test::defaultRobot(), cfg);
  ASSERT_TRUE(env.resetTo(q_start, goal).ok());
  ASSERT_FALSE(sol.trajectory.empty());
  EXPECT_TRUE(sol.trajectory.front().isApprox(q_start));
  const Eigen::VectorXd lo = solver.model().actuatedLower(), hi = solver.model().actuatedUpper();
  for (size_t k = 1; k < sol.trajectory.size(); ++k) {
    const Eigen::VectorXd step = sol.trajectory[k] - sol.trajectory[k - 1];
    EXPECT_LE(step.cwiseAbs().maxCoeff(), env.actionBound() + 1e-12);
    const StepResult r = env.step(step);
    EXPECT_TRUE(r.stable) << "step " << k << " margin " << r.margin;
    EXPECT_TRUE(r.collision_free) << "step " << k;
    EXPECT_TRUE((sol.trajectory[k].array() >= lo.array() - 1e-12).all() && (sol.trajectory[k].array() <= hi.array() + 1e-12).all());
  }
  EXPECT_TRUE(env.q().isApprox(sol.q_final, 1e-12));
  EXPECT_NEAR((env.handPosition() - goal).norm(), sol.final_error, 1e-9);
  // Every answer ends at rest: one zero step (the stop) from the final configuration is safe.
  const StepResult stop = env.step(Eigen::VectorXd::Zero(env.actionSize()));
  EXPECT_TRUE(stop.stable && stop.collision_free) << "stop margin " << stop.margin;
  EXPECT_EQ(sol.hand_path.size(), sol.trajectory.size());
  EXPECT_EQ(sol.zmp_path.size(), sol.trajectory.size());
  EXPECT_GE(sol.min_stability_margin, 0.0);
  // The reported clearance is the exact minimum over every configuration and every pair.
  const RobotModel& m = solver.model();
  KinematicsData data(m);
  double min_dist = 1e9;
  for (const Eigen::VectorXd& q : sol.trajectory) {
    forwardKinematics(m, data, m.fullConfiguration(q));
    min_dist = std::min(min_dist, minCollisionDistance(m, data, m.collision_pairs).distance);
  }
  EXPECT_NEAR(sol.min_collision_distance, min_dist, 1e-12);
  EXPECT_GT(sol.min_collision_distance, 0.0);
}

int runRandomGoals(bool with_policy, double min_success, IkOptions opt = {}) {
  auto solver = solverWith(with_policy);
  EnvConfig sampler_cfg;
  sampler_cfg.seed = 77;
  ReachEnv sampler(test::defaultRobot(), sampler_cfg);
  int reached = 0;
  const int N = 60;
  for (int t = 0; t < N; ++t) {
    EXPECT_TRUE(sampler.reset().ok());
    const Eigen::VectorXd q0 = sampler.q();
    const Eigen::Vector3d goal = sampler.goal();
    auto sol = solver->solve("right", q0, goal, opt);
    EXPECT_TRUE(sol.ok()) << sol.status().message();
    if (!sol.ok()) continue;
    reached += sol->status == IkStatus::kReached;
    if (sol->status == IkStatus::kReached) {
      EXPECT_LE(sol->final_error, opt.tolerance);
    }
    // Without a deadline nothing is cut; a passed one cuts every answer short of the tolerance.
    if (opt.deadline == std::chrono::steady_clock::time_point::max()) {
      EXPECT_FALSE(sol->stopped_at_deadline) << t;
    } else if (opt.deadline <= std::chrono::steady_clock::now() && sol->status != IkStatus::kReached) {
      EXPECT_TRUE(sol->stopped_at_deadline) << t;
    }
    expectTrajectorySafe(*solver, q0, goal, *sol);
  }
  EXPECT_GE(static_cast<double>(reached) / N, min_success) << reached << " of " << N << " reached 1 mm";
  return reached;
}

// Measured: 60 of 60 with and without the policy (bench_ik: 200/200 both; 1000/1000 with the policy
// and 994/1000 without on seed 7); the floor (57 of 60) leaves room for a hard goal, the safety
// checks are exact.
TEST(IkSolver, RefinementAloneReachesOneMillimetreSafely) { runRandomGoals(false, 0.95); }

TEST(IkSolver, PolicyThenRefinementReachesOneMillimetreSafely) {
  if (!std::filesystem::exists(std::string(POISE_MODELS_DIR) + "/poise_fast_policy.bin")) GTEST_SKIP() << "no shipped policy";
  IkOptions opt;
  opt.policy_first = true;
  runRandomGoals(true, 0.95, opt);
}

// The default order is refinement first: with a policy loaded, a goal that refinement alone
// reaches gets exactly refinement's answer (no policy steps); the policy's route runs only where
// refinement misses, and its answer is never worse.
TEST(IkSolver, DefaultOrderIsRefinementFirstPolicyOnlyWhereItMisses) {
  if (!std::filesystem::exists(std::string(POISE_MODELS_DIR) + "/poise_fast_policy.bin")) GTEST_SKIP() << "no shipped policy";
  EXPECT_FALSE(IkOptions{}.policy_first);
  auto with = solverWith(true), without = solverWith(false);
  EnvConfig sampler_cfg;
  sampler_cfg.seed = 78;
  ReachEnv sampler(test::defaultRobot(), sampler_cfg);
  for (int t = 0; t < 30; ++t) {
    ASSERT_TRUE(sampler.reset().ok());
    auto alone = without->solve("right", sampler.q(), sampler.goal(), IkOptions{});
    auto both = with->solve("right", sampler.q(), sampler.goal(), IkOptions{});
    ASSERT_TRUE(alone.ok() && both.ok());
    if (alone->status == IkStatus::kReached) {
      EXPECT_EQ(both->policy_steps, 0) << t;
      EXPECT_TRUE(both->q_final.isApprox(alone->q_final, 1e-12)) << t;
    } else {
      EXPECT_LE(both->final_error, alone->final_error + 1e-12) << t;
    }
  }
}

// Without refinement the policy's rollout is still returned safe (it brakes to rest); it is not precise.
TEST(IkSolver, PolicyAloneReturnsSafeMotion) {
  if (!std::filesystem::exists(std::string(POISE_MODELS_DIR) + "/poise_fast_policy.bin")) GTEST_SKIP() << "no shipped policy";
  IkOptions opt;
  opt.refine = false;
  opt.policy_handover = opt.tolerance;
  runRandomGoals(true, 0.0, opt);
}

// Without restarts and with a tight step budget the solver may fall short, but what it returns is safe.
TEST(IkSolver, ShortBudgetStillSafe) {
  IkOptions opt;
  opt.restarts = 0;
  opt.max_refine_steps = 15;
  opt.max_path_iterations = 8;
  runRandomGoals(false, 0.0, opt);
}

// A deadline that has passed stops planning at once; the answer is still safe (often the start)
// and says that it was cut (stopped_at_deadline); a deadline far away cuts nothing.
TEST(IkSolver, PassedDeadlineStillSafe) {
  IkOptions opt;
  opt.deadline = std::chrono::steady_clock::now();
  EXPECT_LT(runRandomGoals(true, 0.0, opt), 30);
}

TEST(IkSolver, DistantDeadlineCutsNothing) {
  auto solver = solverWith(true);
  EnvConfig sampler_cfg;
  sampler_cfg.seed = 11;
  ReachEnv sampler(test::defaultRobot(), sampler_cfg);
  IkOptions far;
  far.deadline = std::chrono::steady_clock::now() + std::chrono::minutes(10);
  for (int t = 0; t < 10; ++t) {
    ASSERT_TRUE(sampler.reset().ok());
    auto with = solver->solve("right", sampler.q(), sampler.goal(), far);
    auto without = solver->solve("right", sampler.q(), sampler.goal(), IkOptions{});
    ASSERT_TRUE(with.ok() && without.ok());
    EXPECT_FALSE(with->stopped_at_deadline) << t;
    EXPECT_TRUE(with->q_final.isApprox(without->q_final, 1e-12)) << t;
  }
}

// The contract says any number of threads may call solve(); answers are deterministic, so threads
// must reproduce the sequential answers exactly.
TEST(IkSolver, ConcurrentSolvesMatchSequential) {
  auto solver = solverWith(true);
  EnvConfig sampler_cfg;
  sampler_cfg.seed = 5;
  ReachEnv sampler(test::defaultRobot(), sampler_cfg);
  std::vector<std::pair<Eigen::VectorXd, Eigen::Vector3d>> queries;
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(sampler.reset().ok());
    queries.emplace_back(sampler.q(), sampler.goal());
  }
  IkOptions opt;
  std::vector<Eigen::VectorXd> sequential;
  for (const auto& [q0, goal] : queries) sequential.push_back(solver->solve("right", q0, goal, opt)->q_final);
  std::vector<std::vector<Eigen::VectorXd>> threaded(3);
  std::vector<std::thread> threads;
  for (auto& out : threaded)
    threads.emplace_back([&, out_ptr = &out] {
      for (const auto& [q0, goal] : queries) out_ptr->push_back(solver->solve("right", q0, goal, opt)->q_final);
    });
  for (auto& t : threads) t.join();
  for (const auto& out : threaded) {
    ASSERT_EQ(out.size(), sequential.size());
    for (size_t i = 0; i < out.size(); ++i) EXPECT_TRUE(out[i] == sequential[i]) << "query " << i;
  }
}

TEST(IkSolver, BadQueriesNameTheField) {
  auto solver = solverWith(false);
  const RobotModel& m = solver->model();
  const Eigen::VectorXd q = m.actuatedConfiguration(m.q_nominal);
  const Eigen::Vector3d goal(0.15, -0.1, 0.5);
  IkOptions opt;
  struct Case {
    std::string hand;
    Eigen::VectorXd q;
    Eigen::Vector3d goal;
    double tol;
    std::string needle;
  };
  Eigen::VectorXd nan_q = q, limit_q = q;
  nan_q[2] = std::nan("");
  limit_q[0] = 10.0;
  const std::vector<Case> cases = {
      {"third", q, goal, 1e-3, "hand"},
      {"right", Eigen::VectorXd::Zero(5), goal, 1e-3, "start: expected 13"},
      {"right", nan_q, goal, 1e-3, "start.abs_z"},
      {"right", limit_q, goal, 1e-3, "start.abs_y"},
      {"right", q, Eigen::Vector3d(std::nan(""), 0, 0), 1e-3, "goal.x"},
      {"right", q, Eigen::Vector3d(5, 0, 0), 1e-3, "beyond"},
      {"right", q, goal, 0.0, "tolerance"},
      {"right", q, goal, 5.0, "tolerance"},
  };
  for (const Case& c : cases) {
    opt.tolerance = c.tol;
    auto r = solver->solve(c.hand, c.q, c.goal, opt);
    ASSERT_FALSE(r.ok()) << c.needle;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find(c.needle), std::string::npos) << r.status().message();
  }
  // Out-of-range method options are input errors too, named.
  std::vector<std::pair<IkOptions, std::string>> bad_options(4);
  bad_options[0].first.restarts = -1, bad_options[0].second = "restarts";
  bad_options[1].first.max_velocity_change = 0.0, bad_options[1].second = "max_velocity_change";
  bad_options[2].first.max_path_step = std::nan(""), bad_options[2].second = "max_path_step";
  bad_options[3].first.qp_iterations = 0, bad_options[3].second = "qp_iterations";
  for (const auto& [o, needle] : bad_options) {
    auto r = solver->solve("right", q, goal, o);
    ASSERT_FALSE(r.ok()) << needle;
    EXPECT_NE(r.status().message().find(needle), std::string::npos) << r.status().message();
  }
}

}  // namespace
}  // namespace poise
