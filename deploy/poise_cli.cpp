// `poise`: the project's command-line front end. main only dispatches to subcommands.
#include <cstdio>
#include <cstring>
#include <string>

#include "deploy/cli_util.h"

namespace poise::cli {
int robotCommand(int argc, char** argv);
int episodeCommand(int argc, char** argv);
}  // namespace poise::cli

namespace {
void usage() {
  std::fprintf(stderr,
               "usage: poise <command> [flags]\n"
               "  robot    --robot CFG [--q NAME=RAD ...] [--json]   robot summary at a configuration\n"
               "  episode  --robot CFG [--seed S] [--json]           one environment episode, random policy\n");
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    usage();
    return argc < 2 ? poise::cli::kExitBadInput : 0;
  }
  const std::string cmd = argv[1];
  if (cmd == "robot") return poise::cli::robotCommand(argc, argv);
  if (cmd == "episode") return poise::cli::episodeCommand(argc, argv);
  std::fprintf(stderr, "poise: error: unknown command '%s'\n", cmd.c_str());
  usage();
  return poise::cli::kExitBadInput;
}
