// The `poise train` launcher: starts poise-replay, poise-learner and N poise-actor processes on one
// DDS domain (loopback unless dds.* settings or CYCLONEDDS_URI say otherwise: the children inherit
// the environment and get the same --dds-config and dds.* settings),
// shows one progress line refreshed in place each second, restarts any child that dies
// unexpectedly, and stops everything on a stop request (SIGINT/SIGTERM), at max_minutes or at max_steps.
//
// Contract: every child gets SIGTERM, up to 10 s to exit, then SIGKILL; every child is reaped on
// every path (no orphans). Children are forked into the launcher's process group and carry
// PR_SET_PDEATHSIG(SIGTERM), so they also stop when the launcher is killed. Each child's stats file
// (<run>/<name>.json) and log (<run>/<name>.log) live in the run folder, the learner's checkpoints
// in <run>/learner/ (with its evals.csv and policy_<env_steps>.bin files; policy.bin is the final
// policy). At the end <run>/summary.json is written atomically, also after SIGINT/SIGTERM (a
// SIGKILL of the launcher leaves none: the children stop cleanly, see docs/reliability.md).
// Crashes: an actor that dies is restarted (a new stream: what it published arrived); the replay
// is restarted from its snapshot, the actors re-sending what it lacks (replay/replay_server.h,
// "Streams"); the learner is restarted with --resume from its latest checkpoint (updates since
// then are lost and counted, learner.lost_updates). Up to 10 restarts each; a child that exits 2
// (bad input: a corrupt snapshot or checkpoint, set aside) or dies more often ends the run with a
// non-ok Status (poise train: exit 3; the summary is still written). Start order: replay, then
// learner, then actors once the learner reports; readiness is this launch's stats files (an
// earlier launch's are moved aside to *.json.prev first).
// --steps counts the transitions the replay took in this launch, each once across replay restarts
// (actors may be a DDS queue ahead); per actor, the summary has published, received (in this
// launch), lost (published - received, 0 unless something failed), resent and
// retention_dropped transitions, and the run's `result` (the learner's best policy against its
// classical base on the same trials, learner/run_base.h), also printed as the last line. On stop the replay is told to drain (SIGUSR1: admit every batch
// whatever its rate limiter says) before the actors get SIGTERM, so their last batches arrive.
// Step and time limits are checked once a second from the stats files, so a run overshoots
// --steps by up to one second of acting.
// Refusals and faults (each with a message naming it): a run_dir that is not writable; a run_dir
// that holds an earlier run without resume (continue it) or overwrite (start over: its run files
// are deleted); resume without both the checkpoint and the replay snapshot; a child whose stats
// file stops changing for kStaleStatsS (it hung or stopped, or the run folder is gone); a
// replay snapshot or a learner checkpoint that fails to write ("snapshot_error" / "write_error"
// in their stats): the run stops there, since training on would not be durable.
// Not thread-safe: one launch per process (it installs SIGINT/SIGTERM handlers for its duration).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"

namespace poise {

inline constexpr double kStaleStatsS = 30;  // a child's stats are written every second

struct LaunchConfig {
  std::string bin_dir;      // folder holding poise-replay, poise-learner, poise-actor
  std::string run_dir;      // created if missing
  int actors = 2;
  int envs = 2;             // per actor
  std::string preset = "fast";
  std::string robot;        // empty: the processes' default robot
  double max_minutes = 0;   // 0: no time limit
  uint64_t max_steps = 0;   // 0: no step limit (env steps summed over actors)
  uint32_t domain = 0;
  std::vector<std::string> learner_sets;  // --set key=value: each process gets the keys of the sections it reads (dds.*: all)
  std::string dds_config;   // --dds-config FILE (a dds: section), passed to every process
  double actor_rate = 0;     // max env steps/s per actor (poise-actor --max-steps-per-s); 0: unlimited
  int publish_every = 0;     // learner --publish-every K; 0: the learner's default
  bool progress = true;     // print the progress line on stderr
  bool resume = false;      // continue run_dir: the learner loads <run>/learner/checkpoint.bin and the
                            // replay restores <run>/replay.snap (both must exist)
  bool overwrite = false;   // run_dir holds an earlier run: delete its files and start over
  bool progress_in_place = true;  // refresh one line with \r (a terminal); false: a line every progress_every_s
  double progress_every_s = 30;
};

// Whether `dir` holds an earlier run's files; the first one found, or "" (a new or empty folder).
std::string earlierRunFile(const std::string& dir);

// The folder of the running executable (/proc/self/exe), or a non-ok Status.
Result<std::string> executableDir();

// Runs the whole training; returns the summary.json path. Blocks until the run ends.
Result<std::string> runTraining(const LaunchConfig& config);

}  // namespace poise
