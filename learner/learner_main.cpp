// poise-learner: the distributed learner process (learner/learner_process.h). Parses flags, loads
// the preset and overrides (learner/trainer.h loadTrainConfig), wires the learner and runs it until
// SIGINT/SIGTERM or --minutes; exit 0 on a clean stop, 1 on a runtime failure, 2 on bad input.
#include <cstdio>
#include <filesystem>
#include <string>
#include <type_traits>
#include <vector>

#include "common/cli_flags.h"
#include "common/shutdown_signal.h"
#include "learner/learner_process.h"

namespace {

const char* kUsage =
    "usage: poise-learner [--domain N] [--id N] [--robot CFG] [--preset NAME|FILE (or --config FILE)] [--set key=value]...\n"
    "                     [--out DIR] [--publish-every K] [--checkpoint-every N] [--checkpoint-every-s S] [--prefetch D]\n"
    "                     [--minutes M] [--stats PATH] [--resume CHECKPOINT]\n"
    "  network: [--dds-interface IF] [--dds-peers A,B,...] [--dds-config YAML with a dds: section] [--set dds.KEY=V]\n"
    "presets: configs/NAME.yaml (paper, fast, paper_td3) or a YAML file; keys: learner.*, train.*, env.*, replay.*\n";

int usage(const std::string& error) { return poise::cli::processUsageError("poise-learner", error); }

}  // namespace

int main(int argc, char** argv) {
  using namespace poise;
  std::string robot_path, preset;
  std::vector<std::string> overrides;
  LearnerProcessConfig config;
  if (cli::wantsHelp(argc, argv)) {
    std::fprintf(stdout, "%s", kUsage);
    return 0;
  }
  auto args = cli::parseProcessFlags(argc, argv,
                                     {"--robot", "--preset", "--config", "--out", "--stats", "--resume", "--domain", "--id", "--publish-every",
                                      "--checkpoint-every", "--checkpoint-every-s", "--prefetch", "--minutes", dds::kNetworkConfigFlag},
                                     dds::networkFlagAliases());
  if (!args.ok()) return usage(args.status().message());
  const cli::Flags& flags = args->flags;
  robot_path = flags.get("--robot");
  auto preset_file = cli::presetFlag(flags);
  if (!preset_file.ok()) return usage(preset_file.status().message());
  preset = flags.has("--preset") ? flags.get("--preset") : flags.get("--config");
  overrides = args->assignments;
  if (Status st = dds::loadNetworkConfig(flags.get(dds::kNetworkConfigFlag), &overrides, &config.network); !st.ok())
    return usage(st.message());
  config.out_dir = flags.get("--out", config.out_dir);
  config.stats_path = flags.get("--stats", config.stats_path);
  config.resume = flags.get("--resume", config.resume);
  // Integer flags with their ranges (cli::Flags names the flag and the range).
  const auto intFlag = [&](const std::string& flag, int lo, int hi, auto* dst) -> Status {
    auto v = flags.getIntInRange(flag, lo, hi, static_cast<int>(*dst));
    if (!v.ok()) return v.status();
    *dst = static_cast<std::remove_pointer_t<decltype(dst)>>(*v);
    return Status::Ok();
  };
  for (const Status& st : {intFlag("--domain", 0, 232, &config.domain_id), intFlag("--id", 0, 1 << 30, &config.id),
                           intFlag("--publish-every", 1, 1 << 30, &config.publish_every),
                           intFlag("--checkpoint-every", 1, 1 << 30, &config.checkpoint_every),
                           intFlag("--prefetch", 2, 64, &config.prefetch)})
    if (!st.ok()) return usage(st.message());
  auto every_s = flags.getDouble("--checkpoint-every-s", config.checkpoint_every_s);
  if (!every_s.ok()) return usage(every_s.status().message());
  config.checkpoint_every_s = *every_s;
  auto minutes = flags.getDouble("--minutes", config.max_minutes);
  if (!minutes.ok()) return usage(minutes.status().message());
  config.max_minutes = *minutes;

  const std::string preset_path = *preset_file;  // a bare name is configs/NAME.yaml
  if (!preset_path.empty() && !std::filesystem::exists(preset_path)) return usage("--preset: no such file " + preset_path);
  TrainConfig train;
  Status st = loadTrainConfig(preset_path, overrides, &train);
  if (!st.ok()) return usage(st.message());
  if (!robot_path.empty()) train.robot = robot_path;
  if (!preset.empty() && train.preset == "custom") train.preset = std::filesystem::path(preset).stem().string();

  auto created = LearnerProcess::create(train, config);
  if (!created.ok()) return usage(created.status().message());
  auto signals = ShutdownSignal::create();
  if (!signals.ok()) return usage(signals.status().message());

  LearnerProcess& learner = **created;
  st = learner.start();
  if (!st.ok()) {
    std::fprintf(stderr, "poise-learner: %s\n", st.message().c_str());
    return 1;
  }
  std::fprintf(stderr, "[poise-learner] domain %u, hidden %s, batch %d, publish every %d, fingerprint 0x%016llx\n", config.domain_id,
               train.learner.hidden.c_str(), train.learner.batch_size, config.publish_every,
               static_cast<unsigned long long>(learner.fingerprint()));
  while (!(*signals)->wait(std::chrono::milliseconds(500)))
    if (learner.failed() || learner.done()) break;
  const bool failed = learner.failed();
  learner.stop();
  // A checkpoint or policy that could not be written is lost work: an error, not a clean stop.
  const std::string write_error = learner.writeError();
  if (!write_error.empty()) std::fprintf(stderr, "poise-learner: error: %s\n", write_error.c_str());
  std::fprintf(stderr, "[poise-learner] stopped (%s)\n", failed || !write_error.empty() ? "failure" : learner.done() ? "time limit" : "signal");
  return failed || !write_error.empty() ? 1 : 0;
}
