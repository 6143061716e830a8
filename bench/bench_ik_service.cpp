// The gRPC IK service end to end over loopback, on the same random reachable
// goals as bench_ik (EnvConfig seed 4242, ReachEnv::reset(), right hand, tolerance 1 mm):
// "srv" columns: the solver's wall time inside the server (solve_time_ms).
//   1. one client, sequential, trajectories returned: round-trip latency (mean, p50, p99), success
//      at 1 mm (REACHED) and at 1 cm (final error), and the fraction of answers whose trajectory,
//      replayed through a fresh environment, is stable and collision-free at every step and at the
//      final hold (the replay is not timed);
//   2. the same without trajectories (what a controller asking for q_final pays);
//   3. throughput: 8 client threads (one channel each) solving the goals round-robin, solves/s;
//   4. one SolveBatch of all the goals (the server spreads it over its cores), solves/s;
//   and, for the side-by-side, the same queries solved in this process by its own IkSolver.
// Starts its own poise-ik-server on an ephemeral port unless --server HOST:PORT is given.
// Usage: bench_ik_service [--server HOST:PORT] [--token T] [--goals 200] [--threads 8] [--rounds 3]
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "common/environment.h"
#include "ik/ik_solver.h"
#include "deploy/ik_client.h"
#include "deploy/ik_server_child.h"
#include "bench/ik_bench_queries.h"

namespace {

namespace v1 = poise::ik::v1;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

using Goal = poise::bench::IkGoal;
using poise::bench::requestFor;

// Every step of the trajectory and the final hold stable and collision-free, in a fresh env.
bool replaySafe(const poise::RobotModelPtr& model, const Goal& g, const v1::SolveResponse& r) {
  poise::EnvConfig cfg;
  cfg.max_steps = 100000;
  poise::ReachEnv env(model, cfg);
  if (!env.resetTo(g.q0, g.goal).ok() || r.trajectory_size() == 0) return false;
  Eigen::VectorXd prev(g.q0.size()), cur(g.q0.size());
  for (int a = 0; a < prev.size(); ++a) prev[a] = r.trajectory(0).positions(a);
  for (int k = 1; k < r.trajectory_size(); ++k) {
    if (r.trajectory(k).positions_size() != prev.size()) return false;
    for (int a = 0; a < cur.size(); ++a) cur[a] = r.trajectory(k).positions(a);
    const poise::StepResult s = env.step(cur - prev);
    if (!s.stable || !s.collision_free) return false;
    prev = cur;
  }
  const poise::StepResult stop = env.step(Eigen::VectorXd::Zero(env.actionSize()));
  return stop.stable && stop.collision_free;
}

using Stats = poise::bench::LatencyStats;
Stats stats(std::vector<double> v) { return poise::bench::latencyStats(std::move(v)); }
using poise::bench::processCpuSeconds;

int usage(const char* argv0) {
  std::fprintf(stderr, "usage: %s [--server HOST:PORT] [--token T] [--goals 200] [--threads 8] [--rounds 3] [--goal-set random|hard] %s\n", argv0,
               poise::bench::BenchRobot::kUsage);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string server_addr, token;
  int goals_n = 200, threads = 8, rounds = 3;
  bool hard = false;  // --goal-set hard: bench/hard_goals.h
  poise::bench::BenchRobot bot;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has = i + 1 < argc;
    if (bot.take(a, i, argc, argv)) continue;
    if (a == "--server" && has) server_addr = argv[++i];
    else if (a == "--token" && has) token = argv[++i];
    else if (a == "--goals" && has) goals_n = std::atoi(argv[++i]);
    else if (a == "--threads" && has) threads = std::atoi(argv[++i]);
    else if (a == "--rounds" && has) rounds = std::atoi(argv[++i]);
    else if (a == "--goal-set" && has && (std::string(argv[i + 1]) == "random" || std::string(argv[i + 1]) == "hard"))
      hard = std::string(argv[++i]) == "hard";
    else return usage(argv[0]);
  }
  if (goals_n < 1 || threads < 1 || rounds < 1) return usage(argv[0]);

  auto model = poise::loadRobotModel(bot.robot_path);
  if (!model.ok()) {
    std::fprintf(stderr, "%s\n", model.status().message().c_str());
    return 1;
  }
  const std::vector<Goal> goals = hard ? poise::bench::sampleHardGoals(*model, 4242, goals_n, bot.hand)
                                       : poise::bench::sampleGoals(*model, 4242, goals_n, bot.hand);

  std::unique_ptr<poise::ikrpc::IkServerChild> child;
  std::vector<std::string> server_args = bot.serverArgs();
  server_args.insert(server_args.begin(), {"--port", "0"});
  if (server_addr.empty()) {
    auto c = poise::ikrpc::IkServerChild::start(std::string(POISE_BIN_DIR) + "/poise-ik-server", server_args,
                                               "/tmp/bench_ik_service_server.log");
    if (!c.ok()) {
      std::fprintf(stderr, "%s\n", c.status().message().c_str());
      return 1;
    }
    child = std::move(c).value();
    server_addr = child->address();
  }
  auto connect = [&] {
    poise::ikrpc::IkClientOptions o;
    o.target = server_addr;
    o.token = token;
    return std::move(poise::ikrpc::IkClient::connect(o)).value();
  };
  auto client = connect();
  if (!client->waitForReady(milliseconds(10000))) {
    std::fprintf(stderr, "no server at %s\n", server_addr.c_str());
    return 1;
  }
  v1::GetModelInfoResponse info;
  if (!client->modelInfo(&info, milliseconds(5000)).ok()) return 1;
  // Warm-up: connections, caches, the server's thread pool.
  for (int i = 0; i < 20; ++i) {
    v1::SolveResponse r;
    (void)client->solve(requestFor(goals[i % goals.size()], false, bot.hand), &r, milliseconds(10000));
  }

  // 1 and 2: sequential latency.
  struct Run {
    std::vector<double> rtt_ms, server_ms;
    int reached = 0, within_cm = 0, safe = 0, errors = 0;
  };
  auto sequential = [&](bool trajectory) {
    Run run;
    for (int round = 0; round < rounds; ++round) {
      for (const Goal& g : goals) {
        const v1::SolveRequest req = requestFor(g, trajectory, bot.hand);
        v1::SolveResponse r;
        const auto t0 = Clock::now();
        const grpc::Status st = client->solve(req, &r, milliseconds(10000));
        run.rtt_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        if (!st.ok()) {
          ++run.errors;
          continue;
        }
        run.server_ms.push_back(r.solve_time_ms());
        if (round > 0) continue;  // outcomes are deterministic: count them once
        run.reached += r.status() == v1::REACHED;
        run.within_cm += r.final_error() <= 0.01;
        if (trajectory) run.safe += replaySafe(*model, g, r);
      }
    }
    return run;
  };
  const Run with_traj = sequential(true);
  const Run no_traj = sequential(false);

  // The gRPC floor on this machine: GetModelInfo round trips (no solving).
  Run floor;
  for (int i = 0; i < 200 * rounds; ++i) {
    v1::GetModelInfoResponse mi;
    const auto f0 = Clock::now();
    const grpc::Status st = client->modelInfo(&mi, milliseconds(5000));
    floor.rtt_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - f0).count());
    floor.errors += !st.ok();
  }

  // The same queries in-process (this process's own IkSolver with the server's policy), for the
  // side-by-side: what the service adds is the difference.
  Run in_process;
  {
    std::vector<poise::Policy> policies;
    if (bot.policy() != "none") {
      auto p = poise::loadPolicy(bot.policy(), (*model)->fingerprint);
      if (p.ok()) policies.push_back(std::move(p).value());
    }
    auto solver = poise::IkSolver::create(*model, poise::EnvConfig{}, std::move(policies));
    if (solver.ok()) {
      poise::IkOptions opt;
      opt.tolerance = 0.001;
      for (int round = 0; round < rounds; ++round) {
        for (const Goal& g : goals) {
          const auto s0 = Clock::now();
          auto sol = (*solver)->solve(bot.hand, g.q0, g.goal, opt);
          const double ms = std::chrono::duration<double, std::milli>(Clock::now() - s0).count();
          in_process.rtt_ms.push_back(ms);
          in_process.server_ms.push_back(ms);
          if (!sol.ok()) {
            ++in_process.errors;
            continue;
          }
          if (round > 0) continue;
          in_process.reached += sol->status == poise::IkStatus::kReached;
          in_process.within_cm += sol->final_error <= 0.01;
        }
      }
    }
  }

  // 3: throughput with `threads` clients.
  std::atomic<int> next{0}, done{0}, failed{0};
  const int total = threads * static_cast<int>(goals.size()) * rounds;
  std::vector<std::thread> pool;
  const double cpu0 = child ? processCpuSeconds(child->pid()) : -1.0;
  const auto t0 = Clock::now();
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&] {
      auto c = connect();
      for (int i = next++; i < total; i = next++) {
        v1::SolveResponse r;
        const grpc::Status st = c->solve(requestFor(goals[static_cast<size_t>(i) % goals.size()], false, bot.hand), &r, milliseconds(30000));
        if (st.ok()) {
          ++done;
        } else if (failed++ < 3) {
          std::fprintf(stderr, "throughput: %s: %s\n", poise::ikrpc::grpcCodeName(st.error_code()), st.error_message().c_str());
        }
      }
    });
  }
  for (auto& th : pool) th.join();
  const double wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const double cpu1 = child ? processCpuSeconds(child->pid()) : -1.0;

  // 4: one SolveBatch of all the goals (the server spreads a batch over its cores).
  std::vector<double> batch_ms;
  int batch_reached = 0;
  {
    v1::SolveBatchRequest batch;
    for (const Goal& g : goals) *batch.add_queries() = requestFor(g, false, bot.hand);
    for (int round = 0; round < rounds; ++round) {
      v1::SolveBatchResponse br;
      const auto b0 = Clock::now();
      const grpc::Status st = client->solveBatch(batch, &br, milliseconds(60000));
      batch_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - b0).count());
      if (!st.ok()) {
        std::fprintf(stderr, "SolveBatch: %s\n", st.error_message().c_str());
        break;
      }
      if (round == 0)
        for (const auto& r : br.results()) batch_reached += r.status() == v1::REACHED;
    }
  }

  const double n = static_cast<double>(goals.size());
  std::printf("poise-ik-server at %s: robot %s, policy v%llu; %zu goals (%s, seed 4242, %s hand), tolerance 1 mm, %d rounds\n",
              server_addr.c_str(), info.robot_name().c_str(), static_cast<unsigned long long>(info.policy_version()), goals.size(),
              hard ? "hard: bench/hard_goals.h" : "random: EnvConfig", bot.hand.c_str(), rounds);
  std::printf("%-44s %9s %9s %9s %9s %9s %9s %8s %8s %8s\n", "run", "mean ms", "p50 ms", "p99 ms", "max ms", "srv mean", "srv p50", "1 mm",
              "1 cm", "stable");
  auto row = [&](const char* name, const Run& r, bool with_stable) {
    const Stats s = stats(r.rtt_ms), srv = stats(r.server_ms);
    char stable[16];
    if (with_stable) std::snprintf(stable, sizeof(stable), "%.1f%%", 100.0 * r.safe / n);
    else std::snprintf(stable, sizeof(stable), "-");
    std::printf("%-44s %9.3f %9.3f %9.3f %9.3f %9.3f %9.3f %7.1f%% %7.1f%% %8s\n", name, s.mean, s.p50, s.p99, s.max, srv.mean, srv.p50,
                100.0 * r.reached / n, 100.0 * r.within_cm / n, stable);
    if (r.errors) std::printf("  (%d calls failed)\n", r.errors);
  };
  row("Solve, 1 client, trajectory returned", with_traj, true);
  row("Solve, 1 client, q_final only", no_traj, false);
  row("in-process IkSolver::solve (no gRPC)", in_process, false);
  {
    const Stats f = stats(floor.rtt_ms);
    std::printf("%-44s %9.3f %9.3f %9.3f %9.3f   (the gRPC + loopback floor)\n", "GetModelInfo round trip (no solve)", f.mean, f.p50, f.p99, f.max);
  }
  std::printf("throughput: %d client threads, %d solves (q_final only) in %.2f s = %.0f solves/s (%d failed); server on %u cores\n", threads,
              done.load(), wall_s, done.load() / wall_s, failed.load(), std::thread::hardware_concurrency());
  if (cpu0 >= 0 && cpu1 > cpu0 && done.load() > 0) {
    const double cpu_ms = 1000.0 * (cpu1 - cpu0) / done.load();
    std::printf("server CPU per solve during the throughput run: %.3f ms (user + system): %u idle cores would serve ~%.0f solves/s\n",
                cpu_ms, std::thread::hardware_concurrency(), 1000.0 * std::thread::hardware_concurrency() / cpu_ms);
  }
  const Stats b = stats(batch_ms);
  std::printf("SolveBatch of %zu (q_final only): %.1f ms mean over %zu calls = %.0f solves/s, %.1f%% reached 1 mm\n", goals.size(), b.mean,
              batch_ms.size(), b.mean > 0 ? 1000.0 * n / b.mean : 0.0, 100.0 * batch_reached / n);
  if (child && child->stop(milliseconds(10000)) != 0) std::fprintf(stderr, "server did not exit cleanly\n%s", child->log().c_str());
  return 0;
}
