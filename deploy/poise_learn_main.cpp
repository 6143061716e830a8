// `poise learn` (the in-process trainer): the only subcommand that loads LibTorch, so it is its own
// executable, poise-learn, which the `poise` front door starts in its place.
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "common/atomic_file.h"
#include "common/cli_flags.h"
#include "common/shutdown_signal.h"
#include "deploy/eval_report_json.h"
#include "learner/trainer.h"

namespace poise::cli {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

std::string presetPath(const std::string& preset) {
  if (preset.find('/') != std::string::npos || preset.find(".yaml") != std::string::npos) return preset;
  return fs::path(modelsDir()).parent_path().string() + "/configs/" + preset + ".yaml";
}

}  // namespace

int learnCommand(int argc, char** argv) {
  Flags flags({"--preset", "--robot", "--out", "--steps", "--minutes", "--seed", "--resume"}, {"--set"}, {"--overwrite"});
  if (Status st = flags.parse(argc, argv, 1); !st.ok()) return fail("learn", st);
  std::vector<std::string> overrides = flags.all("--set");
  if (flags.has("--robot")) overrides.push_back("robot=" + flags.get("--robot"));
  if (flags.has("--out")) overrides.push_back("train.out_dir=" + flags.get("--out"));
  if (flags.has("--steps")) overrides.push_back("train.total_steps=" + flags.get("--steps"));
  if (flags.has("--minutes")) overrides.push_back("train.max_minutes=" + flags.get("--minutes"));
  if (flags.has("--resume")) overrides.push_back("train.resume=" + flags.get("--resume"));
  if (flags.has("--overwrite")) overrides.push_back("train.overwrite=true");
  if (flags.has("--seed")) {
    const std::string s = flags.get("--seed");
    overrides.insert(overrides.end(), {"env.seed=" + s, "learner.seed=" + s, "replay.seed=" + s});
  }
  TrainConfig cfg;
  if (Status st = loadTrainConfig(presetPath(flags.get("--preset", "fast")), overrides, &cfg); !st.ok()) return fail("learn", st);
  // Ctrl-C or SIGTERM ends the run at the next episode boundary with its evaluation and checkpoint.
  auto signal = ShutdownSignal::create();
  if (!signal.ok()) return fail("learn", signal.status());
  auto summary = runTraining(cfg, [&] { return (*signal)->requested(); });
  if (!summary.ok()) return fail("learn", summary.status());
  std::string stop_reason = summary->stop_reason;
  if (stop_reason == "requested") stop_reason = (*signal)->signalNumber() == SIGTERM ? "SIGTERM" : "SIGINT";
  json out = {{"preset", cfg.preset},
              {"env_steps", summary->env_steps},
              {"episodes", summary->episodes},
              {"updates", summary->updates},
              {"minutes", summary->minutes},
              {"stop_reason", stop_reason},
              {"policy", summary->policy_path},
              {"checkpoint", summary->checkpoint_path},
              {"best_policy", summary->best_policy_path},
              {"best_env_steps", summary->best_env_steps},
              {"best_tolerance", cfg.best_tolerance},
              {"best_success", summary->best_success},
              {"result", {{"policy_path", summary->best_policy_path},
                          {"success", summary->best_success},
                          {"base", summary->base.base},
                          {"base_success", summary->base.base_success},
                          {"beats_base", summary->base.beats_base()},
                          {"worse_than_base", summary->base.worse_than_base()},
                          {"paired", {{"trials", summary->base.paired.trials}, {"diff", summary->base.paired.diff},
                                      {"ci95", {summary->base.paired.ci_low, summary->base.paired.ci_high}},
                                      {"only_policy", summary->base.paired.only_a}, {"only_base", summary->base.paired.only_b},
                                      {"mcnemar_p", summary->base.paired.p_value}}},
                          {"verdict", summary->base.verdict()}}},
              {"final_eval", evalReportJson(summary->final_eval)}};
  if (Status st = writeFileAtomically(cfg.out_dir + "/summary.json", out.dump(2) + "\n"); !st.ok()) return fail("learn", st);
  std::printf("%s\n", out.dump().c_str());
  return kExitOk;
}

}  // namespace poise::cli

// argv[1..] are the flags of `poise learn` (the front door drops the word "learn").
int main(int argc, char** argv) {
  if (poise::cli::wantsHelp(argc, argv)) {
    std::printf("usage: poise learn [--preset paper|fast|paper_td3|FILE] [--robot CFG] [--out DIR] [--steps N] [--minutes M]\n"
                "                   [--seed S] [--resume CKPT] [--overwrite] [--set key=value ...]   in-process training\n");
    return poise::cli::kExitOk;
  }
  return poise::cli::learnCommand(argc, argv);
}
