// Load on the gRPC IK service: N concurrent clients (threads, closed loop: each sends its next
// Solve as soon as the last one is answered) against a real poise-ik-server on loopback, for a
// fixed time per level (default 8, 32 and 64 clients, 10 s each). Queries are the reachable goals
// bench_ik_service uses (EnvConfig seed 4242, ReachEnv::reset(), right hand, tolerance 1 mm,
// q_final only), taken round-robin from a per-client offset. Per level: answered queries/s,
// round-trip latency (p50, p99, max) over every call that ended in the measured window, the
// calls per gRPC status code, the share of OK answers that REACHED 1 mm, and the server's CPU per
// call. Every client has its own channel (its own HTTP/2 connection) unless --shared-channel.
// Starts its own poise-ik-server on an ephemeral port unless --server HOST:PORT is given; the
// clients run on the same machine and share its cores with the server.
// Usage: bench_ik_load [--server HOST:PORT] [--token T] [--clients 8,32,64] [--seconds 10]
//                      [--goals 200] [--shared-channel] [--timeout-ms 10000] [--server-threads N]
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <latch>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bench/ik_bench_queries.h"
#include "deploy/ik_client.h"
#include "deploy/ik_server_child.h"

namespace {

namespace v1 = poise::ik::v1;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using poise::ikrpc::IkClient;

struct Options {
  std::string server, token;
  std::vector<int> clients = {8, 32, 64};
  double seconds = 10.0;
  int goals = 200;
  bool shared_channel = false;
  int timeout_ms = 10000;
  int server_threads = 0;  // 0: the server's default (the cores)
  poise::bench::BenchRobot bot;
};

// What one client thread saw in the measured window.
struct ClientTally {
  std::vector<double> latency_ms;
  std::map<grpc::StatusCode, long> codes;
  long reached = 0;
  std::string first_error;
};

struct LevelResult {
  int clients = 0;
  double wall_s = 0, server_cpu_s = -1;
  std::vector<double> latency_ms;
  std::map<grpc::StatusCode, long> codes;
  long calls = 0, ok = 0, reached = 0;
  std::string first_error;
};

std::vector<int> parseList(const std::string& s) {
  std::vector<int> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(std::atoi(item.c_str()));
  return out;
}

int usage(const char* argv0) {
  std::fprintf(stderr,
               "usage: %s [--server HOST:PORT] [--token T] [--clients 8,32,64] [--seconds 10] [--goals 200] [--shared-channel]"
               " [--timeout-ms 10000] [--server-threads N] %s\n",
               argv0, poise::bench::BenchRobot::kUsage);
  return 2;
}

std::unique_ptr<IkClient> connect(const Options& o, const std::string& target) {
  poise::ikrpc::IkClientOptions c;
  c.target = target;
  c.token = o.token;
  auto client = IkClient::connect(c);
  if (!client.ok()) {
    std::fprintf(stderr, "%s\n", client.status().message().c_str());
    std::exit(2);
  }
  return std::move(client).value();
}

LevelResult runLevel(const Options& o, const std::string& target, const std::vector<v1::SolveRequest>& requests, int clients, pid_t server_pid) {
  std::vector<ClientTally> tally(static_cast<size_t>(clients));
  std::unique_ptr<IkClient> shared;
  if (o.shared_channel) shared = connect(o, target);
  std::latch ready(clients + 1), go(1);
  Clock::time_point until;  // written before `go` opens, read after
  std::vector<std::thread> pool;
  for (int c = 0; c < clients; ++c) {
    pool.emplace_back([&, c] {
      std::unique_ptr<IkClient> own = o.shared_channel ? nullptr : connect(o, target);
      const IkClient& client = o.shared_channel ? *shared : *own;
      size_t next = static_cast<size_t>(c) * 7919 % requests.size();  // clients start at different goals
      v1::SolveResponse warm;
      (void)client.solve(requests[next], &warm, milliseconds(o.timeout_ms));  // the connection is up before timing
      ready.count_down();
      go.wait();
      ClientTally& t = tally[static_cast<size_t>(c)];
      while (Clock::now() < until) {
        v1::SolveResponse r;
        const auto t0 = Clock::now();
        const grpc::Status st = client.solve(requests[next], &r, milliseconds(o.timeout_ms));
        const auto t1 = Clock::now();
        next = (next + 1) % requests.size();
        if (t1 > until) break;  // ended outside the window
        t.latency_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
        ++t.codes[st.error_code()];
        if (st.ok()) t.reached += r.status() == v1::REACHED;
        else if (t.first_error.empty()) t.first_error = std::string(poise::ikrpc::grpcCodeName(st.error_code())) + ": " + st.error_message();
      }
    });
  }
  ready.arrive_and_wait();
  const double cpu0 = server_pid > 0 ? poise::bench::processCpuSeconds(server_pid) : -1.0;
  const auto t0 = Clock::now();
  until = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.seconds));
  go.count_down();
  for (auto& th : pool) th.join();
  LevelResult r;
  r.clients = clients;
  r.wall_s = std::chrono::duration<double>(until - t0).count();
  const double cpu1 = server_pid > 0 ? poise::bench::processCpuSeconds(server_pid) : -1.0;
  if (cpu0 >= 0 && cpu1 >= cpu0) r.server_cpu_s = cpu1 - cpu0;  // includes the calls cut off at the end of the window
  for (const ClientTally& t : tally) {
    r.latency_ms.insert(r.latency_ms.end(), t.latency_ms.begin(), t.latency_ms.end());
    for (const auto& [code, n] : t.codes) r.codes[code] += n;
    r.reached += t.reached;
    if (r.first_error.empty()) r.first_error = t.first_error;
  }
  r.calls = static_cast<long>(r.latency_ms.size());
  r.ok = r.codes.count(grpc::StatusCode::OK) ? r.codes[grpc::StatusCode::OK] : 0;
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has = i + 1 < argc;
    if (o.bot.take(a, i, argc, argv)) continue;
    if (a == "--server" && has) o.server = argv[++i];
    else if (a == "--token" && has) o.token = argv[++i];
    else if (a == "--clients" && has) o.clients = parseList(argv[++i]);
    else if (a == "--seconds" && has) o.seconds = std::atof(argv[++i]);
    else if (a == "--goals" && has) o.goals = std::atoi(argv[++i]);
    else if (a == "--shared-channel") o.shared_channel = true;
    else if (a == "--timeout-ms" && has) o.timeout_ms = std::atoi(argv[++i]);
    else if (a == "--server-threads" && has) o.server_threads = std::atoi(argv[++i]);
    else return usage(argv[0]);
  }
  bool clients_ok = !o.clients.empty();
  for (int c : o.clients) clients_ok = clients_ok && c >= 1 && c <= 1024;
  if (!clients_ok || !(o.seconds > 0 && o.seconds <= 3600) || o.goals < 1 || o.timeout_ms < 1 || o.server_threads < 0) return usage(argv[0]);
  if (!o.server.empty() && o.server_threads > 0) {
    std::fprintf(stderr, "--server-threads: only for the server this program starts (not with --server)\n");
    return 2;
  }

  auto model = poise::loadRobotModel(o.bot.robot_path);
  if (!model.ok()) {
    std::fprintf(stderr, "%s\n", model.status().message().c_str());
    return 1;
  }
  const std::vector<poise::bench::IkGoal> goals = poise::bench::sampleGoals(*model, 4242, o.goals, o.bot.hand);
  if (goals.empty()) return 1;
  std::vector<v1::SolveRequest> requests;
  for (const auto& g : goals) requests.push_back(poise::bench::requestFor(g, false, o.bot.hand));

  std::unique_ptr<poise::ikrpc::IkServerChild> child;
  if (o.server.empty()) {
    std::vector<std::string> args = o.bot.serverArgs();
    args.insert(args.begin(), {"--port", "0"});
    if (o.server_threads > 0) args.insert(args.end(), {"--threads", std::to_string(o.server_threads)});
    auto c = poise::ikrpc::IkServerChild::start(std::string(POISE_BIN_DIR) + "/poise-ik-server", args, "/tmp/bench_ik_load_server.log");
    if (!c.ok()) {
      std::fprintf(stderr, "%s\n", c.status().message().c_str());
      return 1;
    }
    child = std::move(c).value();
    o.server = child->address();
  }
  auto probe = connect(o, o.server);
  v1::GetModelInfoResponse info;
  if (!probe->waitForReady(milliseconds(10000)) || !probe->modelInfo(&info, milliseconds(5000)).ok()) {
    std::fprintf(stderr, "no IK server answering at %s\n", o.server.c_str());
    return 1;
  }

  char date[64];
  const std::time_t now = std::time(nullptr);
  std::strftime(date, sizeof(date), "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
  std::printf("%s; poise-ik-server at %s (%s), policy v%llu; %u cores shared by server and clients; %zu goals (seed 4242), "
              "q_final only, tolerance 1 mm; %.0f s per level; %s; call timeout %d ms\n",
              date, o.server.c_str(), child ? (o.server_threads ? ("--threads " + std::to_string(o.server_threads)).c_str() : "default threads") : "external",
              static_cast<unsigned long long>(info.policy_version()), std::thread::hardware_concurrency(), goals.size(), o.seconds,
              o.shared_channel ? "one channel shared by all clients" : "one channel per client", o.timeout_ms);
  std::printf("%8s %9s %10s %9s %9s %9s %9s %8s %12s  %s\n", "clients", "calls", "queries/s", "p50 ms", "p99 ms", "max ms", "mean ms", "1 mm",
              "srv CPU/call", "calls per status code");
  for (int clients : o.clients) {
    const LevelResult r = runLevel(o, o.server, requests, clients, child ? child->pid() : -1);
    const poise::bench::LatencyStats s = poise::bench::latencyStats(r.latency_ms);
    std::string codes;
    for (const auto& [code, n] : r.codes) codes += (codes.empty() ? "" : ", ") + std::string(poise::ikrpc::grpcCodeName(code)) + " " + std::to_string(n);
    char cpu[32] = "-";
    if (r.server_cpu_s >= 0 && r.calls > 0) std::snprintf(cpu, sizeof(cpu), "%.3f ms", 1000.0 * r.server_cpu_s / static_cast<double>(r.calls));
    std::printf("%8d %9ld %10.0f %9.3f %9.3f %9.3f %9.3f %7.1f%% %12s  %s\n", clients, r.calls, static_cast<double>(r.ok) / r.wall_s, s.p50, s.p99,
                s.max, s.mean, r.ok ? 100.0 * static_cast<double>(r.reached) / static_cast<double>(r.ok) : 0.0, cpu, codes.c_str());
    if (!r.first_error.empty()) std::printf("         first error: %s\n", r.first_error.c_str());
    std::fflush(stdout);
  }
  if (child && child->stop(milliseconds(10000)) != 0) {
    std::fprintf(stderr, "server did not exit cleanly\n%s", child->log().c_str());
    return 1;
  }
  return 0;
}
