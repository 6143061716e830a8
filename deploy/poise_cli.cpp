// `poise`: the project's command-line front end. main only dispatches to subcommands. None of
// them loads LibTorch, so they start in milliseconds; `poise learn`, the one that trains, is the
// executable poise-learn beside this one, which replaces this process (same pid, so signals sent
// to `poise learn` reach the trainer).
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "common/cli_flags.h"
#include "deploy/launcher.h"

#ifndef POISE_SOURCE_DIR_DEFAULT
#define POISE_SOURCE_DIR_DEFAULT "."
#endif

namespace poise::cli {
int robotCommand(int argc, char** argv);
int episodeCommand(int argc, char** argv);
int evalCommand(int argc, char** argv);
int trainCommand(int argc, char** argv);
int ikCommand(int argc, char** argv);
int policyCommand(int argc, char** argv);
int viewCommand(int argc, char** argv);
}  // namespace poise::cli

namespace {
// Each subcommand's usage lines: `poise --help` prints them all, `poise CMD --help` its own.
struct CommandUsage {
  const char* name;
  const char* text;
};
constexpr CommandUsage kUsage[] = {
    {"robot",
     "  robot    --robot CFG [--q NAME=RAD ...] [--json]   robot summary at a configuration\n"
     "  robot init   --urdf FILE --out CFG [--name N]     a draft config from a URDF, every guess commented\n"
     "  robot check  --robot CFG [--samples N] [--seed S] [--json]   every misconfiguration, with the field to change\n"
     "  robot frames --robot CFG [--q NAME=RAD ...] [--json]   every link's pose in W and in its parent\n"},
    {"policy", "  policy migrate --policy FILE [--robot CFG] [--out FILE]   re-stamp a policy made with the text fingerprint\n"},
    {"episode", "  episode  --robot CFG [--seed S] [--hand H] [--json]   one environment episode, random policy\n"},
    {"learn",
     "  learn    [--preset paper|fast|paper_td3|FILE] [--robot CFG] [--out DIR] [--steps N] [--minutes M] [--seed S]\n"
     "           [--resume CKPT] [--overwrite] [--set key=value ...]    in-process training\n"},
    {"eval",
     "  eval     --policy FILE [--robot CFG] [--trials 100] [--seed S] [--shield] [--versus-base] [--json] [--out FILE] [--trials-csv FILE]\n"
     "  eval     --baseline dls|dls-balanced|dls-guarded [--baseline-speed 0.5] [--baseline-ramp 20] [--baseline-limit-gain 0]\n"
     "           [--baseline-ramp-on hand|sum] ...               the classical yardstick\n"
     "  eval     --table RUN_DIR --table RUN_DIR ...       paper Table I: min/max/mean over seeds per checkpoint\n"
     "                                                     (a poise learn run folder, or a poise train one: its learner/)\n"
     "  eval     --policy FILE --goal X Y Z [--shield] [--tolerance 0.01] [--out FILE]\n"
     "                                                     one episode from the nominal pose, every step as JSON\n"},
    {"train",
     "  train    [--actors 2] [--envs 2] [--preset fast] [--robot CFG] [--out DIR] [--minutes M] [--steps N]\n"
     "           [--resume | --overwrite] [--domain D] [--actor-rate R] [--publish-every K] [--set key=value ...]\n"
     "           [--dds-interface IF] [--dds-peers A,B,...] [--dds-config YAML]\n"
     "                                                     distributed training: replay + learner + N actors\n"},
    {"stats",
     "  stats    [--domain D] [--seconds 3] [--out FILE] [--dds-interface IF] [--dds-peers A,B]\n"
     "                                                     one JSON summary of every process on the domain (any host)\n"},
    {"ik",
     "  ik       --server HOST:PORT --hand H --goal X Y Z [--start NAME=RAD ...] [--tolerance M] [--token T]\n"
     "           [--tls-ca FILE] [--tls-server-name NAME] [--trajectory] [--no-refine] [--json] [--timeout-ms N]\n"
     "                                                     one query to a poise-ik-server\n"},
    {"view",
     "  view     --server HOST:PORT [--robot CFG] [--listen 127.0.0.1:8090] [--token T] [--tls-ca FILE] [--tls-server-name NAME]\n"
     "           [--timeout-ms N]                          the robot and its IK answers in a browser\n"},
    {"report", "  report   [--out docs]                              the paper's Table I, Fig. 3 and Figs. 4-6: OUT/paper.md\n"},
};
void usage(std::FILE* out) {
  std::fprintf(out, "usage: poise <command> [flags]   (poise <command> --help: that command's flags)\n");
  for (const CommandUsage& u : kUsage) std::fputs(u.text, out);
}
const CommandUsage* findUsage(const std::string& cmd) {
  for (const CommandUsage& u : kUsage)
    if (cmd == u.name) return &u;
  return nullptr;
}
// Replaces this process with `program` from this executable's folder, passing the flags after the
// subcommand. Returns only on failure.
int execSibling(const char* command, const char* program, int argc, char** argv) {
  char self[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", self, sizeof self - 1);
  if (n <= 0) {
    std::fprintf(stderr, "poise %s: error: cannot find this executable (/proc/self/exe): %s\n", command, std::strerror(errno));
    return poise::cli::kExitFailure;
  }
  std::string path(self, static_cast<size_t>(n));
  path = path.substr(0, path.rfind('/') + 1) + program;
  std::vector<char*> args = {path.data()};
  for (int i = 2; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  ::execv(path.c_str(), args.data());
  std::fprintf(stderr, "poise %s: error: cannot start %s: %s\n", command, path.c_str(), std::strerror(errno));
  return poise::cli::kExitFailure;
}
// `poise report`: the paper's report (tools/report.py, Debian's python3-matplotlib), with this
// executable's folder as its --bin. Returns only on failure.
int execReport(int argc, char** argv) {
  auto dir = poise::executableDir();
  if (!dir.ok()) {
    std::fprintf(stderr, "poise report: error: %s\n", dir.status().message().c_str());
    return poise::cli::kExitFailure;
  }
  std::string bin = *dir;
  std::string python = "/usr/bin/python3", script = std::string(POISE_SOURCE_DIR_DEFAULT) + "/tools/report.py", bin_flag = "--bin";
  std::vector<char*> args = {python.data(), script.data(), bin_flag.data(), bin.data()};
  for (int i = 2; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  ::execv(python.c_str(), args.data());
  std::fprintf(stderr, "poise report: error: cannot start %s %s: %s\n", python.c_str(), script.c_str(), std::strerror(errno));
  return poise::cli::kExitFailure;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    usage(argc < 2 ? stderr : stdout);
    return argc < 2 ? poise::cli::kExitBadInput : 0;
  }
  const std::string cmd = argv[1];
  const CommandUsage* command = findUsage(cmd);
  if (!command) {
    std::fprintf(stderr, "poise: error: unknown command '%s'\n", cmd.c_str());
    usage(stderr);
    return poise::cli::kExitBadInput;
  }
  // `poise CMD --help`: that command's usage, exit 0 (learn, stats and report answer it themselves).
  if (cmd != "learn" && cmd != "stats" && cmd != "report" && poise::cli::wantsHelp(argc, argv, 2)) {
    // The command's lines, each opening as typed: "  poise train [--actors 2] ...".
    std::fputs("usage:\n", stdout);
    const std::string text = command->text, opening = std::string("  ") + command->name;
    for (size_t at = 0; at < text.size();) {
      const size_t end = text.find('\n', at);
      const std::string line = text.substr(at, end - at);
      std::printf("%s\n", line.rfind(opening, 0) == 0 ? ("  poise " + line.substr(2)).c_str() : line.c_str());
      at = end == std::string::npos ? text.size() : end + 1;
    }
    return 0;
  }
  if (cmd == "robot") return poise::cli::robotCommand(argc, argv);
  if (cmd == "episode") return poise::cli::episodeCommand(argc, argv);
  if (cmd == "learn") return execSibling("learn", "poise-learn", argc, argv);
  if (cmd == "stats") return execSibling("stats", "poise-stats", argc, argv);
  if (cmd == "eval") return poise::cli::evalCommand(argc, argv);
  if (cmd == "train") return poise::cli::trainCommand(argc, argv);
  if (cmd == "ik") return poise::cli::ikCommand(argc, argv);
  if (cmd == "policy") return poise::cli::policyCommand(argc, argv);
  if (cmd == "view") return poise::cli::viewCommand(argc, argv);
  if (cmd == "report") return execReport(argc, argv);
  std::fprintf(stderr, "poise: error: unknown command '%s'\n", cmd.c_str());
  usage(stderr);
  return poise::cli::kExitBadInput;
}
