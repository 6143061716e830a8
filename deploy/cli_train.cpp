// `poise train`: the launcher subcommand. Parses flags into a LaunchConfig and runs it
// (deploy/launcher.h); prints the summary path. Exit 0 on a completed or interrupted run.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <nlohmann/json.hpp>
#include <string>

#include "common/cli_flags.h"
#include "deploy/launcher.h"
#include "proto/dds_network.h"

namespace poise::cli {
namespace {

// How many Poise processes publish heartbeats on `domain` (poise-stats listens 1.5 s: every
// process beats once a second), with the run's own network flags. -1 when the probe failed.
int processesOnDomain(const std::string& bin_dir, uint32_t domain, const Flags& flags) {
  std::string cmd = "'" + bin_dir + "/poise-stats' --domain " + std::to_string(domain) + " --seconds 1.5";
  for (const char* f : {"--dds-interface", "--dds-peers", dds::kNetworkConfigFlag})
    if (flags.has(f)) cmd += std::string(" ") + f + " '" + flags.get(f) + "'";
  FILE* p = ::popen((cmd + " 2> /dev/null").c_str(), "r");
  if (!p) return -1;
  std::string out;
  char buf[4096];
  while (size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  if (::pclose(p) != 0) return -1;
  const nlohmann::json j = nlohmann::json::parse(out, nullptr, false);
  if (j.is_discarded() || !j.contains("totals")) return -1;
  return j["totals"].value("processes", -1);
}

}  // namespace

constexpr int kDefaultDomains = 18;

int trainCommand(int argc, char** argv) {
  Flags flags({"--actors", "--envs", "--preset", "--robot", "--out", "--minutes", "--steps", "--domain", "--actor-rate", "--publish-every",
               "--dds-interface", "--dds-peers", dds::kNetworkConfigFlag},
              {"--set"}, {"--resume", "--overwrite"});
  if (Status st = flags.parse(argc, argv, 2); !st.ok()) return fail("train", st);
  LaunchConfig cfg;
  auto actors = flags.getInt("--actors", 2);
  auto envs = flags.getInt("--envs", 2);
  auto minutes = flags.getDouble("--minutes", 0.0);
  auto steps = flags.getDouble("--steps", 0.0);
  auto rate = flags.getDouble("--actor-rate", 0.0);
  auto publish = flags.getInt("--publish-every", 0);
  // Without --domain: 0..17. The test suite takes 18..232 (tests/test_*.cpp), so a run started
  // while ctest runs does not mix with a test's processes.
  auto domain = flags.getInt("--domain", static_cast<int>(::getpid() % kDefaultDomains));
  for (const auto* r : {&actors, &envs, &domain, &publish})
    if (!r->ok()) return fail("train", r->status());
  for (const auto* r : {&minutes, &steps, &rate})
    if (!r->ok()) return fail("train", r->status());
  if (*minutes < 0) return fail("train", invalidArgument("--minutes: must be >= 0"));
  if (*steps < 0) return fail("train", invalidArgument("--steps: must be >= 0"));
  if (*domain < 0 || *domain > 232) return fail("train", invalidArgument("--domain: must be in 0..232"));
  if (*rate < 0) return fail("train", invalidArgument("--actor-rate: must be >= 0"));
  if (*publish < 0) return fail("train", invalidArgument("--publish-every: must be >= 0"));
  cfg.actor_rate = *rate;
  cfg.publish_every = *publish;
  cfg.actors = *actors;
  cfg.envs = *envs;
  cfg.max_minutes = *minutes;
  cfg.max_steps = static_cast<uint64_t>(*steps);
  cfg.domain = static_cast<uint32_t>(*domain);
  cfg.preset = flags.get("--preset", "fast");
  cfg.robot = flags.get("--robot");
  // The network flags travel as dds.* settings (before --set, so an explicit --set wins), checked
  // here once so a typo fails before any process starts.
  cfg.learner_sets = flags.configAssignments(dds::networkFlagAliases());
  for (const std::string& s : flags.all("--set")) cfg.learner_sets.push_back(s);
  cfg.dds_config = flags.get(dds::kNetworkConfigFlag);
  {
    std::vector<std::string> sets = cfg.learner_sets;
    dds::NetworkConfig network;
    if (Status st = dds::loadNetworkConfig(cfg.dds_config, &sets, &network); !st.ok()) return fail("train", st);
  }
  cfg.progress = true;
  cfg.progress_in_place = ::isatty(STDERR_FILENO) != 0;  // a log gets a line every 30 s, not 30 kB of \r
  cfg.resume = flags.has("--resume");
  cfg.overwrite = flags.has("--overwrite");
  std::string out = flags.get("--out");
  if (cfg.resume && out.empty()) return fail("train", invalidArgument("--resume: needs --out RUN_DIR (the run to continue)"));
  if (out.empty()) {
    char b[64];
    const std::time_t t = std::time(nullptr);
    std::tm tm{};
    ::localtime_r(&t, &tm);
    std::strftime(b, sizeof b, "runs/train-%Y%m%d-%H%M%S", &tm);
    out = b;
  }
  cfg.run_dir = out;
  auto bin = executableDir();
  if (!bin.ok()) return fail("train", bin.status());
  cfg.bin_dir = *bin;
  if (!flags.has("--domain")) {
    // Two runs on one host must not share a domain (their replays would take each other's
    // transitions): the pid picks a first candidate, a busy one is passed over.
    for (int attempt = 0;; ++attempt) {
      const int busy = processesOnDomain(cfg.bin_dir, cfg.domain, flags);
      if (busy <= 0) break;  // free, or no probe possible (then the pid's domain, as before)
      if (attempt == 7) return fail("train", Status(StatusCode::kUnavailable, "--domain: 8 domains tried, each has Poise processes on it; give a free one"));
      std::fprintf(stderr, "[poise train] domain %u has %d Poise processes on it; trying another\n", cfg.domain, busy);
      cfg.domain = (cfg.domain + 7) % kDefaultDomains;
    }
  } else if (const int busy = processesOnDomain(cfg.bin_dir, cfg.domain, flags); busy > 0) {
    // Given explicitly, a busy domain is refused: two runs of one fingerprint would mix their
    // transitions without a word.
    return fail("train", invalidArgument("--domain " + std::to_string(cfg.domain) + ": " + std::to_string(busy) +
                                         " Poise processes already run on it (another run); give a free domain or leave --domain out"));
  }
  std::fprintf(stderr, "[poise train] run %s, domain %u, %d actors x %d envs, preset %s\n", out.c_str(), cfg.domain, cfg.actors, cfg.envs,
               cfg.preset.c_str());
  auto summary = runTraining(cfg);
  if (!summary.ok()) {
    // Bad input is 2 and a failure of the launcher itself 1; a child that died is not the
    // caller's input: 3 (the summary is written either way).
    const StatusCode code = summary.status().code();
    const int exit_code = code == StatusCode::kInvalidArgument ? kExitBadInput : code == StatusCode::kInternal ? kExitFailure : kExitChildFailed;
    std::fprintf(stderr, "poise train: error: %s\n", summary.status().message().c_str());
    return exit_code;
  }
  std::printf("%s\n", summary->c_str());
  return kExitOk;
}

}  // namespace poise::cli
