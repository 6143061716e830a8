// poise-actor: one actor process (actor/actor_process.h). Parses flags, loads the robot, config and
// optional initial policy, wires the actor and runs it until SIGINT/SIGTERM; exit 0 on a clean
// stop, 1 on a runtime failure, 2 on bad input.
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "actor/actor_process.h"
#include "common/cli_flags.h"
#include "common/config.h"
#include "common/robot_model.h"
#include "common/shutdown_signal.h"

namespace {

const char* kUsage =
    "usage: poise-actor [--id N (0 or none: automatic)] [--envs M] [--domain N] [--robot CFG] [--policy FILE] [--batch 64] [--seed S]\n"
    "                   [--stats PATH] [--steps-per-second-log SECONDS] [--max-steps-per-s R]\n"
    "                   [--env-state paper|extended|guarded] [--preset NAME|FILE] [--set key=value]...\n"
    "  network: [--dds-interface IF] [--dds-peers A,B,...] [--dds-config YAML with a dds: section] [--set dds.KEY=V]\n"
    "--set is applied after the other flags and the preset\n"
    "config keys: env.* (state, hand, action_bound, ...), noise.* (sigma_start, sigma_min, decay_steps), actor.*\n"
    "--preset (or --config) takes a training preset: configs/NAME.yaml or a file: its env.*, noise.* and actor.* keys apply, the rest is skipped\n";

int usage(const std::string& error) { return poise::cli::processUsageError("poise-actor", error); }

}  // namespace

int main(int argc, char** argv) {
  using namespace poise;
  std::string robot_path, config_path;
  std::vector<std::string> overrides;
  ActorConfig actor;
  int64_t id = 0;  // 64-bit so an automatic id (>= 2^31) can be given back as --set actor.id
  int domain = 0;
  ConfigBinder binder;
  EnvConfig env;
  NoiseConfig noise;
  env.bind(binder);
  noise.bind(binder);
  binder.bind("actor.id", &id);
  binder.bind("actor.domain", &domain);
  binder.bind("actor.envs", &actor.envs);
  binder.bind("actor.batch", &actor.batch);
  binder.bind("actor.seed", &actor.seed);
  binder.bind("actor.policy", &actor.policy_path);
  binder.bind("actor.stats_path", &actor.stats_path);
  binder.bind("actor.log_every_s", &actor.log_every_s);
  binder.bind("actor.max_steps_per_s", &actor.max_steps_per_s);
  binder.bind("actor.shield", &actor.shield);
  binder.bind("actor.claim_window_s", &actor.claim_window_s);
  binder.bind("actor.retain_rows", &actor.retain_rows);
  if (cli::wantsHelp(argc, argv)) {
    std::fprintf(stdout, "%s", kUsage);
    return 0;
  }
  const std::vector<std::pair<std::string, std::string>> aliases = {
      {"--env-state", "env.state"}, {"--id", "actor.id"},         {"--domain", "actor.domain"},
      {"--envs", "actor.envs"},     {"--batch", "actor.batch"},   {"--seed", "actor.seed"},
      {"--policy", "actor.policy"}, {"--stats", "actor.stats_path"}, {"--steps-per-second-log", "actor.log_every_s"},
      {"--max-steps-per-s", "actor.max_steps_per_s"}};
  auto args = cli::parseProcessFlags(argc, argv, {"--robot", "--config", "--preset", dds::kNetworkConfigFlag}, dds::withNetworkFlagAliases(aliases));
  if (!args.ok()) return usage(args.status().message());
  robot_path = args->flags.get("--robot");
  auto preset_file = cli::presetFlag(args->flags);
  if (!preset_file.ok()) return usage(preset_file.status().message());
  config_path = *preset_file;
  overrides = args->assignments;
  if (Status st = dds::loadNetworkConfig(args->flags.get(dds::kNetworkConfigFlag), &overrides, &actor.network); !st.ok())
    return usage(st.message());
  if (!config_path.empty()) {
    const Status st = binder.loadYamlFile(config_path, {"env", "noise", "actor"});
    if (!st.ok()) return usage(st.message());
  }
  for (const std::string& o : overrides) {
    const Status st = binder.setAssignment(o);
    if (!st.ok()) return usage(st.message());
  }
  if (id < 0 || id > 0xffffffffLL) return usage("--id: must be in [0, 4294967295] (0 or no --id: an automatic id, unique across hosts)");
  if (domain < 0 || domain > 232) return usage("--domain: must be in [0, 232]");
  actor.id = static_cast<uint32_t>(id);
  actor.domain_id = static_cast<uint32_t>(domain);

  auto model = loadRobotModel(robot_path.empty() ? defaultRobotConfigPath() : robot_path);
  if (!model.ok()) return usage(model.status().message());
  auto created = ActorProcess::create(*model, env, noise, actor);
  if (!created.ok()) return usage(created.status().message());
  auto signals = ShutdownSignal::create();
  if (!signals.ok()) return usage(signals.status().message());

  ActorProcess& a = **created;
  const Status st = a.start();
  if (!st.ok()) {
    std::fprintf(stderr, "poise-actor: %s\n", st.message().c_str());
    return st.code() == StatusCode::kInvalidArgument ? 2 : 1;  // 2: a duplicate id is the caller's to fix
  }
  std::fprintf(stderr, "[poise-actor %u] %s, domain %d, %d envs, batch %d, state %s, fingerprint 0x%016llx\n", a.id(), a.origin().c_str(),
               domain, actor.envs, actor.batch, env.state.c_str(), static_cast<unsigned long long>(a.fingerprint()));
  while (!(*signals)->wait(std::chrono::milliseconds(500)))
    if (a.failed()) break;
  const bool failed = a.failed();
  a.stop();
  std::fprintf(stderr, "[poise-actor %u] stopped (%s)\n", a.id(), failed ? "failure" : "signal");
  return failed ? 1 : 0;
}
