// IK baselines side by side on the same random reachable goals of the default robot
// (EnvConfig seed 4242, right hand, tolerance 1 mm), one process, one thread:
//   (b) IkSolver in-process with the shipped policy in both orders of its two routes (policy +
//       refinement first; refinement first, the default), and its refinement alone
//   (c) the shipped policy alone, no refinement
//   (d) plain damped least squares, no balance awareness, retried from random starts until the
//       answer is statically stable and collision-free ("the approach the paper calls slow")
//   (e) KDL ChainIkSolverPos_LMA on the W -> hand chain, no stability (when KDL is installed)
// Per row: success at 1 mm and 1 cm (error under the tolerance AND, except for KDL, the answer
// safe), the fraction of answers that are stable and collision-free, within the joint limits, and
// solve times. "Safe" for (b)/(c) is checked by replaying the returned trajectory through a fresh
// environment (dynamic ZMP, every step and the stop); for (d)/(e), which return a posture only, it
// is the static check (CoM projection inside the support polygon, capsules apart).
//
// Usage: bench_ik [--goals N] [--seed S] [--goal-set random|hard] [--cpu-time] [--verbose] [--only INDEX]
//   (--goal-set hard: bench/hard_goals.h's goals near the workspace and balance limits, the torso at
//   its ends, across the body and behind the shoulder)
//   (--verbose prints every goal the solver misses and the slowest ones; --only studies one goal)
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <functional>
#include <map>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Cholesky>

#include "bench/hard_goals.h"
#include "common/kinematics.h"
#include "common/self_collision.h"
#include "ik/ik_solver.h"
#ifdef POISE_HAVE_KDL
#include "bench/kdl_chain.h"
#endif

namespace {

using poise::IkSolver;
using poise::ReachEnv;
using poise::RobotModel;
using poise::RobotModelPtr;

struct Query {
  Eigen::VectorXd q_start, q_goal;  // q_goal: the stable configuration the goal was taken from
  Eigen::Vector3d p_W_goal;
  std::string part;                 // --goal-set hard: which part of the hard set
};

// Exactly ReachEnv::reset()'s draws (goal configuration, then start), keeping the goal configuration.
std::string g_hand = "right";  // --hand: the end effector every baseline solves for

std::vector<Query> makeQueries(const RobotModelPtr& m, int count, uint64_t seed, bool hard) {
  if (hard) {  // bench/hard_goals.h
    std::vector<Query> out;
    for (auto& g : poise::bench::sampleHardGoals(m, seed, count, g_hand)) out.push_back({g.q0, g.q_goal, g.goal, g.part});
    return out;
  }
  poise::EnvConfig c;
  c.seed = seed;
  c.hand = g_hand;
  ReachEnv env(m, c);
  std::vector<Query> out;
  poise::KinematicsData data(*m);
  const int hand = m->findEndEffector(g_hand);
  for (int i = 0; i < count; ++i) {
    Query q;
    if (!env.sampleRestingConfiguration(&q.q_goal).ok() || !env.sampleRestingConfiguration(&q.q_start).ok()) break;
    poise::forwardKinematics(*m, data, m->fullConfiguration(q.q_goal));
    q.p_W_goal = poise::endEffectorPosition(*m, data, hand);
    out.push_back(std::move(q));
  }
  return out;
}

struct Outcome {
  double time_us = 0.0;
  double error = 1e9;          // m, final hand error
  bool safe = false;           // stable and collision-free (see the header comment for which check)
  bool within_limits = true;
  int periods = 0;             // control periods of the returned motion ((b)/(c) only)
  double min_margin = NAN;     // m, the smallest static stability margin along the answer ((b)/(c) only)
};

struct Row {
  std::string name;
  std::vector<Outcome> outcomes;
};

// Static checks of a posture at rest: CoM projection inside the polygon, capsules apart, limits.
struct StaticChecker {
  RobotModelPtr model;
  ReachEnv env;
  explicit StaticChecker(RobotModelPtr m) : model(m), env(m, poise::EnvConfig{}) {}
  bool withinLimits(const Eigen::VectorXd& q) const {
    const Eigen::VectorXd lo = model->actuatedLower(), hi = model->actuatedUpper();
    return (q.array() >= lo.array() - 1e-9).all() && (q.array() <= hi.array() + 1e-9).all();
  }
  bool stableAndFree(const Eigen::VectorXd& q) { return env.isRestingStable(q); }
  // Static margin (CoM projection to the polygon edge), m.
  double margin(const Eigen::VectorXd& q) {
    poise::KinematicsData data(*model);
    poise::forwardKinematics(*model, data, model->fullConfiguration(q));
    return env.supportPolygon().signedDistance(poise::staticZmp(data));
  }
};

// Replays an IkSolver trajectory in a fresh environment: every step within the bound and safe, the
// stop safe, and the end where the solver says.
bool replaySafe(const RobotModelPtr& m, const Query& q, const poise::IkSolution& sol) {
  poise::EnvConfig cfg;
  cfg.max_steps = 1000000;
  ReachEnv env(m, cfg);
  if (!env.resetTo(q.q_start, q.p_W_goal).ok() || sol.trajectory.empty()) return false;
  for (size_t k = 1; k < sol.trajectory.size(); ++k) {
    const Eigen::VectorXd step = sol.trajectory[k] - sol.trajectory[k - 1];
    if (step.cwiseAbs().maxCoeff() > env.actionBound() + 1e-12) return false;
    const poise::StepResult r = env.step(step);
    if (!r.stable || !r.collision_free) return false;
  }
  if (!env.q().isApprox(sol.q_final, 1e-12)) return false;
  const poise::StepResult stop = env.step(Eigen::VectorXd::Zero(env.actionSize()));
  return stop.stable && stop.collision_free;
}

// Wall clock by default; with --cpu-time the thread's CPU time, which leaves out the time other
// processes take the core away (this machine's 2 cores are shared, so wall-clock tails are noisy).
bool g_cpu_time = false;

double nowUs() {
  if (g_cpu_time) {
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return 1e6 * static_cast<double>(ts.tv_sec) + 1e-3 * static_cast<double>(ts.tv_nsec);
  }
  return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

Row runSolver(const std::string& name, const IkSolver& solver, const RobotModelPtr& m, const std::vector<Query>& qs,
              const poise::IkOptions& opt, bool verbose) {
  Row row{name, {}};
  StaticChecker check(m);
  for (size_t i = 0; i < qs.size(); ++i) {
    const Query& q = qs[i];
    const double t0 = nowUs();
    auto sol = solver.solve(g_hand, q.q_start, q.p_W_goal, opt);
    Outcome o;
    o.time_us = nowUs() - t0;
    if (sol.ok()) {
      o.error = sol->final_error;
      o.safe = replaySafe(m, q, *sol);
      o.within_limits = check.withinLimits(sol->q_final);
      o.periods = static_cast<int>(sol->trajectory.size()) - 1;
      o.min_margin = sol->min_stability_margin;
    }
    if (verbose && (!sol.ok() || sol->status != poise::IkStatus::kReached)) {
      std::printf("  %s miss #%zu: err %.2f mm, policy %d + refine %d steps, min margin %.1f mm, start / goal config margin %.1f / %.1f mm%s%s, %s\n",
                  name.c_str(), i, 1e3 * o.error, sol.ok() ? sol->policy_steps : -1, sol.ok() ? sol->refine_steps : -1,
                  sol.ok() ? 1e3 * sol->min_stability_margin : 0.0, 1e3 * check.margin(q.q_start), 1e3 * check.margin(q.q_goal),
                  q.part.empty() ? "" : ", ", q.part.c_str(), sol.ok() ? "" : sol.status().message().c_str());
    }
    row.outcomes.push_back(o);
  }
  if (verbose) {  // the slowest goals, to see what the tail is made of
    std::vector<size_t> idx(qs.size());
    for (size_t i = 0; i < idx.size(); ++i) idx[i] = i;
    std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return row.outcomes[a].time_us > row.outcomes[b].time_us; });
    for (size_t k = 0; k < std::min<size_t>(3, idx.size()); ++k)
      std::printf("  %s slow #%zu: %.0f us, err %.2f mm, %d periods\n", name.c_str(), idx[k], row.outcomes[idx[k]].time_us,
                  1e3 * row.outcomes[idx[k]].error, row.outcomes[idx[k]].periods);
  }
  return row;
}

// (d) Plain DLS on the hand position from the start, then from uniform random starts, until the
// answer is within the tolerance and statically stable and collision-free, or `tries` are spent.
// Returns the best safe answer if any, else the last one.
Row runDlsRetry(const RobotModelPtr& m, const std::vector<Query>& qs, double tolerance, int tries, int iterations) {
  Row row{"(d) DLS + random restarts until stable (" + std::to_string(tries) + " tries)", {}};
  StaticChecker check(m);
  poise::KinematicsData data(*m);
  const int n = m->numActuated(), hand = m->findEndEffector(g_hand);
  const Eigen::VectorXd lo = m->actuatedLower(), hi = m->actuatedUpper();
  Eigen::MatrixXd J_W_hand(3, n);
  poise::Rng rng(99);
  const double damping = 0.01;  // m
  for (const Query& q : qs) {
    const double t0 = nowUs();
    Outcome best;
    Eigen::VectorXd x = q.q_start;
    for (int t = 0; t < tries; ++t) {
      if (t > 0)
        for (int a = 0; a < n; ++a) x[a] = rng.uniform(lo[a], hi[a]);
      double err = 1e9;
      for (int k = 0; k < iterations; ++k) {
        poise::forwardKinematics(*m, data, m->fullConfiguration(x));
        const Eigen::Vector3d e_W = q.p_W_goal - poise::endEffectorPosition(*m, data, hand);
        err = e_W.norm();
        if (err < 0.1 * tolerance) break;
        poise::endEffectorJacobian(*m, data, hand, J_W_hand);
        const Eigen::Matrix3d A = J_W_hand * J_W_hand.transpose() + damping * damping * Eigen::Matrix3d::Identity();
        Eigen::VectorXd dq = J_W_hand.transpose() * A.llt().solve(e_W);
        const double peak = dq.cwiseAbs().maxCoeff();
        if (peak > 0.3) dq *= 0.3 / peak;  // a trust region keeps the linearisation honest
        x = (x + dq).cwiseMax(lo).cwiseMin(hi);
      }
      if (err > tolerance) continue;
      const bool safe = check.stableAndFree(x);
      if (safe || t == tries - 1) best = Outcome{0.0, err, safe, true};
      if (safe) break;
    }
    if (best.error > 1e8) {  // never within the tolerance: report the last try's answer
      poise::forwardKinematics(*m, data, m->fullConfiguration(x));
      best.error = (q.p_W_goal - poise::endEffectorPosition(*m, data, hand)).norm();
      best.safe = check.stableAndFree(x);
    }
    best.time_us = nowUs() - t0;
    row.outcomes.push_back(best);
  }
  return row;
}

#ifdef POISE_HAVE_KDL
Row runKdl(const RobotModelPtr& m, const std::vector<Query>& qs) {
  Row row{"(e) KDL ChainIkSolverPos_LMA, no stability", {}};
  StaticChecker check(m);
  const int hand = m->findEndEffector(g_hand);
  poise::bench::KdlArmChain kdl(*m, hand);
  poise::KinematicsData data(*m);
  // The chain must agree with our kinematics before its answers mean anything.
  double fk_gap = 0.0;
  for (const Query& q : qs) {
    poise::forwardKinematics(*m, data, m->fullConfiguration(q.q_start));
    fk_gap = std::max(fk_gap, (kdl.handPosition(q.q_start) - poise::endEffectorPosition(*m, data, hand)).norm());
  }
  std::printf("KDL chain: %u joints, %u segments, largest FK disagreement with ours %.2e m\n", kdl.chain().getNrOfJoints(),
              kdl.chain().getNrOfSegments(), fk_gap);
  Eigen::VectorXd x;
  for (const Query& q : qs) {
    const double t0 = nowUs();
    kdl.solve(q.q_start, q.p_W_goal, &x);
    Outcome o;
    o.time_us = nowUs() - t0;
    poise::forwardKinematics(*m, data, m->fullConfiguration(x));
    o.error = (q.p_W_goal - poise::endEffectorPosition(*m, data, hand)).norm();
    o.within_limits = check.withinLimits(x);
    o.safe = check.stableAndFree(x);
    row.outcomes.push_back(o);
  }
  return row;
}
#endif

void printTable(const std::vector<Row>& rows, bool kdl_ignores_safety) {
  std::printf("\n| method | reached 1 mm | reached 1 cm | stable + collision-free | within limits | mean us | p50 us | p99 us | motion, periods (p50 / p99) | min margin, mm |\n");
  std::printf("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
  for (const Row& r : rows) {
    const bool ignore_safety = kdl_ignores_safety && r.name.rfind("(e)", 0) == 0;
    const double N = static_cast<double>(r.outcomes.size());
    double mm = 0, cm = 0, safe = 0, lim = 0, sum = 0, min_margin = INFINITY;
    std::vector<double> t, periods;
    for (const Outcome& o : r.outcomes) {
      const bool counts = ignore_safety || o.safe;
      mm += counts && o.error <= 0.001;
      cm += counts && o.error <= 0.01;
      safe += o.safe;
      lim += o.within_limits;
      sum += o.time_us;
      t.push_back(o.time_us);
      periods.push_back(o.periods);
      if (!std::isnan(o.min_margin)) min_margin = std::min(min_margin, o.min_margin);
    }
    char margin[32] = "-";
    if (std::isfinite(min_margin)) std::snprintf(margin, sizeof margin, "%.1f", 1e3 * min_margin);
    auto pct = [](std::vector<double> v, double p) {
      std::sort(v.begin(), v.end());
      return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
    };
    const std::string motion = pct(periods, 1.0) > 0 ? std::to_string(static_cast<int>(pct(periods, 0.5))) + " / " +
                                                           std::to_string(static_cast<int>(pct(periods, 0.99)))
                                                     : "posture only";
    std::printf("| %s | %.1f%% | %.1f%% | %.1f%% | %.1f%% | %.0f | %.0f | %.0f | %s | %s |\n", r.name.c_str(), 100 * mm / N, 100 * cm / N,
                100 * safe / N, 100 * lim / N, sum / N, pct(t, 0.5), pct(t, 0.99), motion.c_str(), margin);
  }
}

}  // namespace

int main(int argc, char** argv) {
  int goals = 200;
  bool verbose = false;
  int only = -1;  // one goal's index, to study it
  uint64_t seed = 4242;
  bool hard = false;  // --goal-set hard: bench/hard_goals.h instead of the environment's random goals
  std::string policy_path, robot_path = poise::defaultRobotConfigPath();  // policy: the shipped warm start for the default robot
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--goals") && i + 1 < argc) goals = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--verbose")) verbose = true;
    else if (!std::strcmp(argv[i], "--cpu-time")) g_cpu_time = true;
    else if (!std::strcmp(argv[i], "--only") && i + 1 < argc) only = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--seed") && i + 1 < argc) seed = std::strtoull(argv[++i], nullptr, 10);
    else if (!std::strcmp(argv[i], "--policy") && i + 1 < argc) policy_path = argv[++i];
    else if (!std::strcmp(argv[i], "--robot") && i + 1 < argc) robot_path = argv[++i];
    else if (!std::strcmp(argv[i], "--hand") && i + 1 < argc) g_hand = argv[++i];
    else if (!std::strcmp(argv[i], "--goal-set") && i + 1 < argc && (!std::strcmp(argv[i + 1], "random") || !std::strcmp(argv[i + 1], "hard")))
      hard = !std::strcmp(argv[++i], "hard");
    else {
      std::fprintf(stderr, "usage: %s [--robot CFG] [--hand H] [--goals N] [--seed S] [--goal-set random|hard] [--policy FILE|none] [--cpu-time] [--verbose] [--only INDEX]\n"
                           "  --policy: default the shipped poise_fast_policy.bin for the default robot, none for another robot\n", argv[0]);
      return 2;
    }
  }
  auto model_or = poise::loadRobotModel(robot_path);
  if (!model_or.ok()) {
    std::fprintf(stderr, "%s\n", model_or.status().message().c_str());
    return 1;
  }
  const RobotModelPtr model = *model_or;
  if (model->findEndEffector(g_hand) < 0) {
    std::fprintf(stderr, "--hand %s: no such end effector in %s\n", g_hand.c_str(), model->name.c_str());
    return 2;
  }
  if (policy_path.empty()) policy_path = robot_path == poise::defaultRobotConfigPath() ? poise::modelsDir() + "/poise_fast_policy.bin" : "none";
  std::vector<poise::Policy> policies;
  if (policy_path != "none") {
    auto policy = poise::loadPolicy(policy_path, model->fingerprint);
    if (!policy.ok()) {
      std::fprintf(stderr, "%s\n", policy.status().message().c_str());
      return 1;
    }
    policies.push_back(std::move(policy).value());
  }
  const bool have_policy = !policies.empty();
  auto with_policy = std::move(IkSolver::create(model, poise::EnvConfig{}, std::move(policies))).value();
  auto without_policy = std::move(IkSolver::create(model, poise::EnvConfig{}, {})).value();
  std::vector<Query> qs = makeQueries(model, goals, seed, hard);
  if (only >= 0 && only < static_cast<int>(qs.size())) qs = {qs[only]};
  std::printf("%s: %zu %s goals (seed %llu, %s hand), tolerance 1 mm, one thread, times: %s; policy %s\n", model->name.c_str(),
              qs.size(), hard ? "hard (bench/hard_goals.h)" : "random (EnvConfig)", static_cast<unsigned long long>(seed), g_hand.c_str(),
              g_cpu_time ? "thread CPU time" : "wall clock", policy_path.c_str());
  if (hard) {
    std::map<std::string, int> per_part;
    for (const Query& q : qs) ++per_part[q.part];
    for (const auto& [part, k] : per_part) std::printf("  %s: %d goals\n", part.c_str(), k);
  }

  poise::IkOptions opt;  // defaults: 1 mm, trajectories returned (as a service would)
  std::vector<Row> rows;
  if (have_policy) {
    poise::IkOptions policy_first = opt;
    policy_first.policy_first = true;
    rows.push_back(runSolver("(b) IkSolver: policy + refinement first, refinement alone if it misses", *with_policy, model, qs, policy_first, verbose));
    poise::IkOptions refine_first = opt;
    refine_first.policy_first = false;
    rows.push_back(runSolver("(b'') IkSolver: refinement first, policy + refinement if it misses (the default)", *with_policy, model, qs, refine_first, verbose));
  }
  rows.push_back(runSolver("(b') IkSolver: refinement only", *without_policy, model, qs, opt, verbose));
  if (have_policy) {
    poise::IkOptions policy_only = opt;
    policy_only.refine = false;
    policy_only.policy_handover = opt.tolerance;  // alone, the policy runs until the tolerance or no progress
    rows.push_back(runSolver("(c) policy only, no refinement", *with_policy, model, qs, policy_only, false));
  }
  rows.push_back(runDlsRetry(model, qs, opt.tolerance, 50, 100));
#ifdef POISE_HAVE_KDL
  rows.push_back(runKdl(model, qs));
#else
  std::printf("(e) skipped: built without orocos-kdl\n");
#endif
  printTable(rows, true);
  std::printf("\nsuccess: error <= tolerance and the answer safe ((e): error only); safe for (b)/(c): the trajectory replayed "
              "(dynamic ZMP, every step and the stop); for (d)/(e): static (CoM projection, capsules) of the answer\n");
  return 0;
}
