// poise-learner: the distributed learner process (learner/learner_process.h). Parses flags, loads
// the preset and overrides (learner/trainer.h loadTrainConfig), wires the learner and runs it until
// SIGINT/SIGTERM or --minutes; exit 0 on a clean stop, 1 on a runtime failure, 2 on bad input.
#include <cstdio>
#include <filesystem>
#include <string>
#include <type_traits>
#include <vector>

#include "learner/learner_process.h"
#include "proto/shutdown_signal.h"

namespace {

const char* kUsage =
    "usage: poise-learner [--domain N] [--id N] [--robot CFG] [--preset NAME|FILE] [--set key=value]...\n"
    "                     [--out DIR] [--publish-every K] [--checkpoint-every N] [--prefetch D]\n"
    "                     [--minutes M] [--stats PATH] [--resume CHECKPOINT]\n"
    "presets: configs/NAME.yaml (paper, fast) or a YAML file; keys: learner.*, train.*, env.*, replay.*\n";

int usage(const std::string& error) {
  std::fprintf(stderr, "poise-learner: %s\n%s", error.c_str(), kUsage);
  return 2;
}

bool parseInt(const std::string& s, long long* out) {
  try {
    size_t pos = 0;
    *out = std::stoll(s, &pos);
    return pos == s.size();
  } catch (...) {
    return false;
  }
}

}  // namespace

int main(int argc, char** argv) {
  using namespace poise;
  std::string robot_path, preset;
  std::vector<std::string> overrides;
  LearnerProcessConfig config;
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
    long long n = 0;
    auto intFlag = [&](long long lo, long long hi, auto* dst) {
      if (!parseInt(value, &n) || n < lo || n > hi)
        return usage(flag + ": expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got '" + value + "'");
      *dst = static_cast<std::remove_pointer_t<decltype(dst)>>(n);
      return 0;
    };
    int rc = 0;
    if (flag == "--robot") robot_path = value;
    else if (flag == "--preset") preset = value;
    else if (flag == "--set") overrides.push_back(value);
    else if (flag == "--out") config.out_dir = value;
    else if (flag == "--stats") config.stats_path = value;
    else if (flag == "--resume") config.resume = value;
    else if (flag == "--domain") rc = intFlag(0, 232, &config.domain_id);
    else if (flag == "--id") rc = intFlag(0, 1u << 30, &config.id);
    else if (flag == "--publish-every") rc = intFlag(1, 1 << 30, &config.publish_every);
    else if (flag == "--checkpoint-every") rc = intFlag(1, 1 << 30, &config.checkpoint_every);
    else if (flag == "--prefetch") rc = intFlag(2, 64, &config.prefetch);
    else if (flag == "--minutes") {
      try {
        config.max_minutes = std::stod(value);
      } catch (...) {
        return usage("--minutes: expected a number, got '" + value + "'");
      }
    } else return usage("unknown flag " + flag);
    if (rc != 0) return rc;
  }

  // A bare preset name means configs/NAME.yaml.
  std::string preset_path = preset;
  if (!preset.empty() && preset.find('/') == std::string::npos && preset.find(".yaml") == std::string::npos)
    preset_path = "configs/" + preset + ".yaml";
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
  std::fprintf(stderr, "[poise-learner] stopped (%s)\n", failed ? "failure" : learner.done() ? "time limit" : "signal");
  return failed ? 1 : 0;
}
