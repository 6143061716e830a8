// poise-replay: the replay server process (replay/replay_server.h). Parses flags, loads the robot
// and config, wires the server and runs it until SIGINT/SIGTERM; exit 0 on a clean stop, 1 on a
// runtime failure, 2 on bad input.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "common/config.h"
#include "common/robot_model.h"
#include "proto/shutdown_signal.h"
#include "replay/replay_server.h"

namespace {

const char* kUsage =
    "usage: poise-replay [--robot CFG] [--domain N] [--config YAML] [--set key=value]...\n"
    "                    [--env-state extended|paper] [--snapshot PATH] [--snapshot-every-s S] [--stats PATH]\n"
    "config keys: replay.* (capacity, sampler, ...), env.* (state, hand, ...), server.*\n";

int usage(const std::string& error) {
  std::fprintf(stderr, "poise-replay: %s\n%s", error.c_str(), kUsage);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace poise;
  std::string robot_path, config_path, env_state;
  std::vector<std::string> overrides;
  ReplayServerConfig server;
  std::string snapshot_every;
  for (int i = 1; i < argc; ++i) {
    std::string flag = argv[i], value;
    const size_t eq = flag.find('=');
    if (flag.rfind("--", 0) == 0 && eq != std::string::npos) {
      value = flag.substr(eq + 1);
      flag = flag.substr(0, eq);
    } else if (flag == "--help" || flag == "-h") {
      std::fprintf(stdout, "%s", kUsage);
      return 0;
    } else if (i + 1 < argc) {
      value = argv[++i];
    } else {
      return usage(flag + ": missing value");
    }
    if (flag == "--robot") robot_path = value;
    else if (flag == "--config") config_path = value;
    else if (flag == "--set") overrides.push_back(value);
    else if (flag == "--env-state") env_state = value;
    else if (flag == "--domain") overrides.push_back("server.domain=" + value);
    else if (flag == "--snapshot") overrides.push_back("server.snapshot_path=" + value);
    else if (flag == "--snapshot-every-s") overrides.push_back("server.snapshot_every_s=" + value);
    else if (flag == "--stats") overrides.push_back("server.stats_path=" + value);
    else return usage("unknown flag " + flag);
  }

  EnvConfig env;
  ReplayConfig replay;
  int domain = 0;
  ConfigBinder binder;
  env.bind(binder);
  replay.bind(binder);
  server.bind(binder);
  binder.bind("server.domain", &domain);
  if (!config_path.empty()) {
    const Status st = binder.loadYamlFile(config_path);
    if (!st.ok()) return usage(st.message());
  }
  if (!env_state.empty()) overrides.push_back("env.state=" + env_state);
  for (const std::string& o : overrides) {
    const Status st = binder.setAssignment(o);
    if (!st.ok()) return usage(st.message());
  }
  if (domain < 0 || domain > 232) return usage("--domain: must be in [0, 232]");
  server.domain_id = static_cast<uint32_t>(domain);

  auto model = loadRobotModel(robot_path.empty() ? defaultRobotConfigPath() : robot_path);
  if (!model.ok()) return usage(model.status().message());
  auto created = ReplayServer::create(*model, env, replay, server);
  if (!created.ok()) return usage(created.status().message());
  auto signals = ShutdownSignal::create();
  if (!signals.ok()) return usage(signals.status().message());

  ReplayServer& s = **created;
  const Status st = s.start();
  if (!st.ok()) {
    std::fprintf(stderr, "poise-replay: %s\n", st.message().c_str());
    return 1;
  }
  std::fprintf(stderr, "[poise-replay] domain %d, capacity %d, state %s, fingerprint 0x%016llx\n", domain, replay.capacity,
               env.state.c_str(), static_cast<unsigned long long>(s.fingerprint()));
  while (!(*signals)->wait(std::chrono::milliseconds(500)))
    if (s.failed()) break;
  const bool failed = s.failed();
  s.stop();
  std::fprintf(stderr, "[poise-replay] stopped (%s)\n", failed ? "failure" : "signal");
  return failed ? 1 : 0;
}
