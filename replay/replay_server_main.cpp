// poise-replay: the replay server process (replay/replay_server.h). Parses flags, loads the robot
// and config, wires the server and runs it until SIGINT/SIGTERM; exit 0 on a clean stop, 1 on a
// runtime failure, 2 on bad input.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <thread>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "common/cli_flags.h"
#include "common/config.h"
#include "common/robot_model.h"
#include "common/shutdown_signal.h"
#include "replay/replay_server.h"

namespace {

const char* kUsage =
    "usage: poise-replay [--robot CFG] [--domain N] [--preset NAME|FILE] [--set key=value]...\n"
    "                    [--env-state paper|extended|guarded] [--snapshot PATH] [--snapshot-every-s S] [--stats PATH]\n"
    "  network: [--dds-interface IF] [--dds-peers A,B,...] [--dds-config YAML with a dds: section] [--set dds.KEY=V]\n"
    "--set is applied after the other flags and the preset\n"
    "config keys: replay.* (capacity, sampler, ...), env.* (state, hand, ...), server.*, rate.*\n"
    "a snapshot that fails its check is kept as PATH.bad-<unix ms> and the replay exits 2, unless\n"
    "--set server.start_empty_on_bad_snapshot=true (then it starts empty)\n"
    "--preset (or --config) takes a training preset: configs/NAME.yaml or a file; its env.* and replay.* sections apply, and the rate\n"
    "limiter defaults to the preset's ratio: rate.samples_per_insert = learner.batch_size * train.updates_per_step,\n"
    "rate.min_size = train.warmup_steps (set rate.samples_per_insert=0 to turn it off).\n";

// SIGUSR1: the launcher is about to stop the actors; take their last batches (ReplayServer::drain).
volatile std::sig_atomic_t g_drain = 0;
void onDrain(int) { g_drain = 1; }

int usage(const std::string& error) { return poise::cli::processUsageError("poise-replay", error); }

}  // namespace

int main(int argc, char** argv) {
  using namespace poise;
  std::string robot_path, config_path;
  std::vector<std::string> overrides;
  ReplayServerConfig server;
  if (cli::wantsHelp(argc, argv)) {
    std::fprintf(stdout, "%s", kUsage);
    return 0;
  }
  const std::vector<std::pair<std::string, std::string>> aliases = {{"--env-state", "env.state"},
                                                                    {"--domain", "server.domain"},
                                                                    {"--snapshot", "server.snapshot_path"},
                                                                    {"--snapshot-every-s", "server.snapshot_every_s"},
                                                                    {"--stats", "server.stats_path"}};
  auto args = cli::parseProcessFlags(argc, argv, {"--robot", "--config", "--preset", dds::kNetworkConfigFlag}, dds::withNetworkFlagAliases(aliases));
  if (!args.ok()) return usage(args.status().message());
  robot_path = args->flags.get("--robot");
  auto preset_file = cli::presetFlag(args->flags);
  if (!preset_file.ok()) return usage(preset_file.status().message());
  config_path = *preset_file;
  overrides = args->assignments;
  if (Status st = dds::loadNetworkConfig(args->flags.get(dds::kNetworkConfigFlag), &overrides, &server.network); !st.ok())
    return usage(st.message());

  EnvConfig env;
  ReplayConfig replay;
  int domain = 0;
  // The preset's ratio, read from the same file as the learner's (defaults as in TrainConfig).
  int batch_size = 64, updates_per_step = 1, warmup_steps = 5000;
  server.rate.samples_per_insert = -1;  // -1 / 0: derived from the preset below unless set
  server.rate.min_size = 0;
  ConfigBinder binder;
  env.bind(binder);
  replay.bind(binder);
  server.bind(binder);
  binder.bind("server.domain", &domain);
  binder.bind("learner.batch_size", &batch_size);
  binder.bind("train.updates_per_step", &updates_per_step);
  binder.bind("train.warmup_steps", &warmup_steps);
  if (!config_path.empty()) {
    const Status st = binder.loadYamlFile(
        config_path, {"env", "replay", "server", "rate", "learner.batch_size", "train.updates_per_step", "train.warmup_steps"});
    if (!st.ok()) return usage(st.message());
  }
  for (const std::string& o : overrides) {
    const Status st = binder.setAssignment(o);
    if (!st.ok()) return usage(st.message());
  }
  if (domain < 0 || domain > 232) return usage("--domain: must be in [0, 232]");
  if (server.rate.samples_per_insert < 0) server.rate.samples_per_insert = static_cast<double>(batch_size) * updates_per_step;
  if (server.rate.min_size <= 0) server.rate.min_size = std::max(warmup_steps, batch_size);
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
    // A bad snapshot is bad input (it was set aside, never overwritten); anything else is runtime.
    const bool bad_input = st.code() == StatusCode::kDataLoss || st.code() == StatusCode::kInvalidArgument;
    return bad_input ? 2 : 1;
  }
  std::fprintf(stderr,
               "[poise-replay] domain %d, capacity %d, state %s, fingerprint 0x%016llx, rate limiter %.0f samples per insert "
               "(tolerance %.0f inserts, min size %lld)\n",
               domain, replay.capacity, env.state.c_str(), static_cast<unsigned long long>(s.fingerprint()),
               server.rate.samples_per_insert, server.rate.tolerance_inserts, static_cast<long long>(server.rate.min_size));
  struct sigaction drain_action {};
  drain_action.sa_handler = onDrain;
  sigemptyset(&drain_action.sa_mask);
  ::sigaction(SIGUSR1, &drain_action, nullptr);
  bool drained = false;
  const pid_t parent = ::getppid();
  while (!(*signals)->wait(std::chrono::milliseconds(100))) {
    if (s.failed()) break;
    if (g_drain && !drained) {
      drained = true;
      s.drain();
      std::fprintf(stderr, "[poise-replay] draining: admitting every batch until stop\n");
    }
  }
  if (parent != 1 && ::getppid() != parent && !s.failed()) {
    // The launcher died (PR_SET_PDEATHSIG sent the stop): the actors are stopping at this moment
    // too, flushing their last batches. Take them before the final snapshot.
    s.drain();
    std::fprintf(stderr, "[poise-replay] the launcher is gone: taking the actors' last batches for 3 s\n");
    for (int i = 0; i < 30 && !s.failed(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const bool failed = s.failed();
  const Status stopped = s.stop();
  if (!stopped.ok()) std::fprintf(stderr, "poise-replay: error: %s\n", stopped.message().c_str());
  std::fprintf(stderr, "[poise-replay] stopped (%s)\n", failed || !stopped.ok() ? "failure" : "signal");
  return failed || !stopped.ok() ? 1 : 0;
}
