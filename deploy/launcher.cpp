// The `poise train` launcher (see launcher.h for the contract).
#include "deploy/launcher.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "common/atomic_file.h"

namespace poise {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

volatile sig_atomic_t g_stop_signal = 0;
void onStopSignal(int sig) { g_stop_signal = sig; }

constexpr int kMaxRestartsPerActor = 10;
constexpr int kMaxRestartsPerService = 10;  // replay, learner
// How long a child may take to stop after SIGTERM before SIGKILL. The learner makes a final
// evaluation, the comparison with its base and a checkpoint; the replay a final snapshot of up to
// its capacity; on a loaded machine both take tens of seconds, and a SIGKILLed learner leaves the
// replay blocked writing to it.
constexpr auto kActorStopTimeout = std::chrono::seconds(10);
constexpr auto kLearnerStopTimeout = std::chrono::seconds(180);
constexpr auto kReplayStopTimeout = std::chrono::seconds(120);

// One supervised child process. fork + exec; stdout/stderr appended to its log.
struct Child {
  std::string name;   // "replay", "learner", "actor1", ...
  std::string exe;
  std::vector<std::string> args;
  std::string log_path, stats_path;
  pid_t pid = -1;
  int exit_code = -1;  // last exit code; -1 when killed by a signal or never exited
  int term_signal = 0; // the signal that ended it, if one did
  bool killed = false; // needed SIGKILL
  int restarts = 0;
  nlohmann::json carried = nlohmann::json::object();  // counters of earlier incarnations (actors)
  // Liveness from the stats file: when it last changed (or the child started).
  Clock::time_point stats_changed_at{};
  fs::file_time_type stats_mtime{};

  bool running() const { return pid > 0; }

  // Seconds since the stats file last changed (or since the spawn, before the first write).
  double statsAgeS() {
    std::error_code ec;
    const fs::file_time_type t = fs::last_write_time(stats_path, ec);
    if (!ec && t != stats_mtime) {
      stats_mtime = t;
      stats_changed_at = Clock::now();
    }
    return std::chrono::duration<double>(Clock::now() - stats_changed_at).count();
  }

  Status spawn() {
    stats_changed_at = Clock::now();
    const pid_t parent = ::getpid();
    const pid_t p = ::fork();
    if (p < 0) return Status(StatusCode::kInternal, name + ": fork: " + std::strerror(errno));
    if (p == 0) {
      // Child (the launcher is single-threaded, so this is safe before exec).
      ::prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (::getppid() != parent) ::_exit(127);
      const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (fd >= 0) {
        ::dup2(fd, 1);
        ::dup2(fd, 2);
        ::close(fd);
      }
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(exe.c_str()));
      for (auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      ::execv(exe.c_str(), argv.data());
      std::fprintf(stderr, "exec %s: %s\n", exe.c_str(), std::strerror(errno));
      ::_exit(127);
    }
    pid = p;
    return Status::Ok();
  }

  // Non-blocking reap; true when the child has exited (pid reset, exit_code set).
  bool reap() {
    if (pid <= 0) return false;
    int st = 0;
    const pid_t r = ::waitpid(pid, &st, WNOHANG);
    if (r != pid) return false;
    exit_code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    term_signal = WIFSIGNALED(st) ? WTERMSIG(st) : 0;
    pid = -1;
    return true;
  }
  // "SIGKILL" for a death by signal, "" otherwise.
  std::string signalName() const {
    if (term_signal == 0) return "";
    const char* name = ::sigabbrev_np(term_signal);
    return name ? std::string("SIG") + name : std::to_string(term_signal);
  }
  // "code 3", or "signal SIGKILL".
  std::string howItEnded() const { return term_signal ? "signal " + signalName() : "code " + std::to_string(exit_code); }
};

nlohmann::json readJson(const std::string& path) {
  std::ifstream in(path);
  if (!in) return nlohmann::json::object();
  try {
    auto j = nlohmann::json::parse(in);
    return j.is_object() ? j : nlohmann::json::object();
  } catch (...) {
    return nlohmann::json::object();
  }
}

uint64_t u64(const nlohmann::json& j, const char* key) {
  if (!j.contains(key) || !j[key].is_number()) return 0;
  return j[key].get<uint64_t>();
}
double f64(const nlohmann::json& j, const char* key) {
  if (!j.contains(key) || !j[key].is_number()) return 0.0;
  return j[key].get<double>();
}

// SIGTERM to every running child, wait up to `timeout` (together), SIGKILL the rest, reap all.
void stopAll(std::vector<Child*> children, std::chrono::seconds timeout) {
  for (Child* c : children)
    if (c->running()) ::kill(c->pid, SIGTERM);
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    bool any = false;
    for (Child* c : children) {
      c->reap();
      any = any || c->running();
    }
    if (!any) return;
    if (Clock::now() > deadline) break;
    std::this_thread::sleep_for(milliseconds(50));
  }
  for (Child* c : children) {
    if (!c->running()) continue;
    std::fprintf(stderr, "\n[poise train] %s (pid %d) did not exit within %lld s of SIGTERM: SIGKILL\n", c->name.c_str(), c->pid,
                 static_cast<long long>(timeout.count()));
    ::kill(c->pid, SIGKILL);
    c->killed = true;
    int st = 0;
    ::waitpid(c->pid, &st, 0);  // SIGKILL cannot be ignored: this returns promptly
    c->pid = -1;
    c->exit_code = -1;
  }
}

std::string fmtCount(double v) {
  char b[32];
  if (v >= 1e6) std::snprintf(b, sizeof b, "%.2fM", v / 1e6);
  else if (v >= 1e4) std::snprintf(b, sizeof b, "%.1fk", v / 1e3);
  else std::snprintf(b, sizeof b, "%.0f", v);
  return b;
}

std::string fmtDuration(double s) {
  if (!std::isfinite(s) || s < 0) return "--";
  char b[32];
  const long t = std::lround(s);
  std::snprintf(b, sizeof b, "%ld:%02ld", t / 60, t % 60);
  return b;
}

// Why a child exited: the last line of its log that starts with "<program>: " (its error; a usage
// text may follow it), else the last non-empty line; at most 400 characters.
std::string lastLogLine(const std::string& path, const std::string& program) {
  std::ifstream in(path);
  std::string line, last, error;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    last = line;
    if (line.rfind(program + ": ", 0) == 0) error = line;
  }
  const std::string& why = error.empty() ? last : error;
  return why.size() > 400 ? why.substr(0, 400) + "..." : why;
}

// Counters of an actor across incarnations: the current stats plus what earlier ones reported.
uint64_t actorTotal(const Child& a, const nlohmann::json& now, const char* key) { return u64(now, key) + u64(a.carried, key); }

// The files a run leaves in its folder (launcher.h): the ones that mark an earlier run, and the
// ones --overwrite deletes.
bool isRunFile(const std::string& name) {
  static const char* kExact[] = {"summary.json", "replay.snap", "replay.snap.tmp", "replay.snap.sampled", "learner"};
  if (std::find_if(std::begin(kExact), std::end(kExact), [&](const char* n) { return name == n; }) != std::end(kExact)) return true;
  for (const char* prefix : {"replay.", "learner.", "actor"}) {
    if (name.rfind(prefix, 0) != 0) continue;
    if (name.find(".json") != std::string::npos || name.find(".log") != std::string::npos) return true;
  }
  return false;
}

}  // namespace

std::string earlierRunFile(const std::string& dir) {
  std::error_code ec;
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (isRunFile(e.path().filename().string())) found.push_back(e.path().filename().string());
  if (found.empty()) return "";
  std::sort(found.begin(), found.end());
  return found.front();
}

Result<std::string> executableDir() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) return Status(StatusCode::kInternal, "/proc/self/exe: " + ec.message());
  return p.parent_path().string();
}

Result<std::string> runTraining(const LaunchConfig& cfg) {
  if (cfg.actors < 1) return invalidArgument("--actors: must be >= 1");
  if (cfg.envs < 1) return invalidArgument("--envs: must be >= 1");
  if (cfg.domain > 232) return invalidArgument("--domain: must be in 0..232");
  for (const char* n : {"poise-replay", "poise-learner", "poise-actor"}) {
    const fs::path exe = fs::path(cfg.bin_dir) / n;
    if (::access(exe.c_str(), X_OK) != 0) return notFound(exe.string() + ": not found or not executable");
  }
  std::error_code ec;
  fs::create_directories(cfg.run_dir, ec);
  if (ec) return invalidArgument("--out: " + cfg.run_dir + ": cannot create: " + ec.message());
  const fs::path run = fs::absolute(cfg.run_dir);
  if (Status st = checkWritableFolder(run.string()); !st.ok()) return invalidArgument("--out: " + run.string() + " is not writable: " + st.message());
  if (cfg.resume && cfg.overwrite) return invalidArgument("--overwrite: starts the run over; it cannot be given with --resume");
  if (!cfg.resume) {
    const std::string earlier = earlierRunFile(run.string());
    if (!earlier.empty() && !cfg.overwrite)
      return invalidArgument("--out: " + run.string() + " holds an earlier run (" + earlier +
                             "); continue it with --resume, or delete it and start over with --overwrite");
    if (!earlier.empty()) {
      for (const auto& e : fs::directory_iterator(run, ec))
        if (isRunFile(e.path().filename().string())) fs::remove_all(e.path(), ec);
      if (ec) return invalidArgument("--overwrite: cannot delete the earlier run in " + run.string() + ": " + ec.message());
      std::fprintf(stderr, "[poise train] --overwrite: deleted the earlier run's files in %s\n", run.c_str());
    }
  }
  const std::string dom = std::to_string(cfg.domain);
  auto file = [&](const std::string& n) { return (run / n).string(); };

  // A preset name is configs/NAME.yaml: from the working directory, else the source tree the
  // binaries were built in (bin_dir/../../configs); passed on as a file path.
  std::string preset = cfg.preset;
  if (preset.find('/') == std::string::npos && preset.find(".yaml") == std::string::npos) {
    for (const fs::path& c : {fs::path("configs") / (preset + ".yaml"), fs::path(cfg.bin_dir) / ".." / ".." / "configs" / (preset + ".yaml")})
      if (fs::exists(c)) {
        preset = fs::absolute(c).lexically_normal().string();
        break;
      }
  }
  // Every process reads the same preset and the same --set overrides, each taking the keys of
  // the sections it uses, so the reward, the state layout, the noise and the ratio agree.
  auto forwarded = [&](std::initializer_list<const char*> sections) {
    std::vector<std::string> out;
    for (const std::string& kv : cfg.learner_sets)
      for (const char* sec : sections)
        if (kv.rfind(std::string(sec) + ".", 0) == 0 || kv.rfind(std::string(sec) + "=", 0) == 0) {
          out.insert(out.end(), {"--set", kv});
          break;
        }
    return out;
  };
  if (!fs::exists(preset)) return invalidArgument("--preset: no such preset file or configs/NAME.yaml: " + cfg.preset);
  for (const std::string& kv : cfg.learner_sets) {
    const std::string section = kv.substr(0, kv.find_first_of(".="));
    static const char* kKnown[] = {"env", "learner", "replay", "noise", "train", "rate", "server", "actor", "dds"};
    if (std::find(std::begin(kKnown), std::end(kKnown), section) == std::end(kKnown))
      return invalidArgument("--set " + kv + ": unknown section '" + section + "' (env, learner, replay, noise, train, rate, server, actor, dds)");
  }
  Child replay;
  replay.name = "replay";
  replay.exe = (fs::path(cfg.bin_dir) / "poise-replay").string();
  replay.stats_path = file("replay.json");
  replay.log_path = file("replay.log");
  replay.args = {"--domain", dom, "--stats", replay.stats_path, "--snapshot", file("replay.snap")};
  if (!cfg.robot.empty()) replay.args.insert(replay.args.end(), {"--robot", cfg.robot});
  replay.args.insert(replay.args.end(), {"--config", preset});
  // Every process takes the network settings.
  std::vector<std::string> network_args;
  if (!cfg.dds_config.empty()) network_args = {"--dds-config", fs::absolute(cfg.dds_config).string()};
  for (const std::string& a : forwarded({"dds"})) network_args.push_back(a);
  replay.args.insert(replay.args.end(), network_args.begin(), network_args.end());
  for (const std::string& a : forwarded({"env", "replay", "server", "rate", "learner.batch_size", "train.updates_per_step",
                                          "train.warmup_steps"}))
    replay.args.push_back(a);

  Child learner;
  learner.name = "learner";
  learner.exe = (fs::path(cfg.bin_dir) / "poise-learner").string();
  learner.stats_path = file("learner.json");
  learner.log_path = file("learner.log");
  learner.args = {"--domain", dom, "--preset", preset, "--out", file("learner"), "--stats", learner.stats_path};
  if (!cfg.robot.empty()) learner.args.insert(learner.args.end(), {"--robot", cfg.robot});
  if (cfg.publish_every > 0) learner.args.insert(learner.args.end(), {"--publish-every", std::to_string(cfg.publish_every)});
  for (const std::string& a : forwarded({"env", "learner", "replay", "noise", "train"})) learner.args.push_back(a);
  learner.args.insert(learner.args.end(), network_args.begin(), network_args.end());
  if (cfg.resume) {
    const std::string ckpt = (run / "learner" / "checkpoint.bin").string();
    if (!fs::exists(ckpt)) return invalidArgument("--resume: no checkpoint at " + ckpt);
    // Without the snapshot the replay would start empty: every transition of the run gone.
    if (!fs::exists(file("replay.snap")))
      return invalidArgument("--resume: no replay snapshot at " + file("replay.snap") +
                             " (the run's transitions; see its summary.json for why it was not written)");
    learner.args.insert(learner.args.end(), {"--resume", ckpt});
  }

  std::vector<Child> actors(static_cast<size_t>(cfg.actors));
  for (int i = 0; i < cfg.actors; ++i) {
    Child& a = actors[static_cast<size_t>(i)];
    const std::string id = std::to_string(i + 1);
    a.name = "actor" + id;
    a.exe = (fs::path(cfg.bin_dir) / "poise-actor").string();
    a.stats_path = file(a.name + ".json");
    a.log_path = file(a.name + ".log");
    a.args = {"--id", id, "--envs", std::to_string(cfg.envs), "--domain", dom, "--stats", a.stats_path};
    if (!cfg.robot.empty()) a.args.insert(a.args.end(), {"--robot", cfg.robot});
    if (cfg.actor_rate > 0) a.args.insert(a.args.end(), {"--max-steps-per-s", std::to_string(cfg.actor_rate)});
    a.args.insert(a.args.end(), {"--config", preset});
    for (const std::string& f : forwarded({"env", "noise", "actor"})) a.args.push_back(f);
    a.args.insert(a.args.end(), network_args.begin(), network_args.end());
  }
  std::vector<Child*> all{&replay, &learner};
  for (auto& a : actors) all.push_back(&a);
  std::vector<Child*> actor_ptrs;
  for (auto& a : actors) actor_ptrs.push_back(&a);

  // Stop requests for the duration of the run; the previous handlers are restored at the end.
  g_stop_signal = 0;
  struct sigaction sa {}, old_int {}, old_term {};
  sa.sa_handler = onStopSignal;
  sigemptyset(&sa.sa_mask);
  ::sigaction(SIGINT, &sa, &old_int);
  ::sigaction(SIGTERM, &sa, &old_term);

  Status error = Status::Ok();
  std::string stop_reason;
  const auto started = Clock::now();
  // Readiness is this launch's stats files: an earlier launch's (a --resume) are moved aside first.
  for (Child* c : all)
    if (fs::exists(c->stats_path)) fs::rename(c->stats_path, c->stats_path + ".prev", ec);
  // What the replay held before this launch (its snapshot), from its first stats: this launch's
  // progress and per-actor receipts are counted above it, across replay restarts.
  bool have_baseline = false;
  uint64_t baseline_inserted = 0;
  nlohmann::json baseline_per_actor = nlohmann::json::object();
  auto takeBaseline = [&](const nlohmann::json& rj) {
    if (have_baseline || !rj.contains("inserted")) return;
    have_baseline = true;
    baseline_inserted = u64(rj, "inserted") - std::min(u64(rj, "inserted"), u64(rj, "inserted_since_start"));
    if (rj.contains("restored_per_actor") && rj["restored_per_actor"].is_object()) baseline_per_actor = rj["restored_per_actor"];
  };
  // Transitions of actor `id` the replay took in this launch.
  auto receivedThisLaunch = [&](const nlohmann::json& rj, const std::string& id) -> uint64_t {
    const uint64_t now = rj.contains("per_actor") && rj["per_actor"].contains(id) ? rj["per_actor"][id].get<uint64_t>() : 0;
    const uint64_t before = baseline_per_actor.contains(id) ? baseline_per_actor[id].get<uint64_t>() : 0;
    return now - std::min(now, before);
  };
  uint64_t learner_lost_updates = 0, learner_updates_at_death = 0;
  bool learner_lost_pending = false;
  // The replay or the learner died: logs it and says whether it may start again (its stats file
  // kept as .dead-N); if not (bad input, exit 2, or too many deaths), `error` says why.
  auto mayRestart = [&](Child& c) -> bool {
    std::fprintf(stderr, "\n[poise train] poise-%s exited unexpectedly (%s)", c.name.c_str(), c.howItEnded().c_str());
    if (c.exit_code == 2 || c.restarts >= kMaxRestartsPerService) {
      error = Status(StatusCode::kUnavailable, "poise-" + c.name + " exited unexpectedly (" + c.howItEnded() + ")" +
                                                   (c.exit_code == 2 ? "" : " " + std::to_string(c.restarts + 1) + " times") + "; see " +
                                                   c.log_path);
      std::fprintf(stderr, "\n");
      return false;
    }
    ++c.restarts;
    fs::rename(c.stats_path, c.stats_path + ".dead-" + std::to_string(c.restarts), ec);
    return true;
  };

  // Waits (bounded) for a child's first stats file. A stop request during start-up ends the run as
  // a stop, not as a start-up failure: with Ctrl-C the children get the signal too and may already
  // have exited.
  auto awaitFirstStats = [](Child& c, int seconds) -> Status {
    const auto deadline = Clock::now() + std::chrono::seconds(seconds);
    while (!fs::exists(c.stats_path) && Clock::now() < deadline && !g_stop_signal && !c.reap())
      std::this_thread::sleep_for(milliseconds(50));
    if (g_stop_signal) return Status::Ok();
    if (!c.running())
      return Status(StatusCode::kUnavailable,
                    "poise-" + c.name + " exited at start (" + c.howItEnded() + "): " + lastLogLine(c.log_path, "poise-" + c.name) + "; see " + c.log_path);
    if (!fs::exists(c.stats_path))
      return Status(StatusCode::kDeadlineExceeded,
                    "poise-" + c.name + ": no stats within " + std::to_string(seconds) + " s; " +
                        (fs::exists(fs::path(c.stats_path).parent_path()) ? "see " + c.log_path
                                                                           : "the run folder " + fs::path(c.stats_path).parent_path().string() + " is gone"));
    return Status::Ok();
  };
  // Replay first (so the actors' first batches find a reader), then learner, then actors. The
  // learner loads LibTorch and builds its networks: actors start once it reports (bounded).
  error = replay.spawn();
  if (error.ok()) error = awaitFirstStats(replay, 15);
  if (error.ok()) takeBaseline(readJson(replay.stats_path));
  if (error.ok() && !g_stop_signal) error = learner.spawn();
  if (error.ok() && !g_stop_signal) error = awaitFirstStats(learner, 60);
  for (auto& a : actors)
    if (error.ok() && !g_stop_signal) error = a.spawn();

  uint64_t last_steps = 0;
  std::vector<double> actor_lags;  // per tick: learner weights version minus the actors' mean version in use
  double actor_lag_now = 0;
  auto last_t = Clock::now();
  double steps_per_s = 0;
  bool printed = false;
  Clock::time_point last_line{};  // when the last progress line was printed
  while (error.ok()) {
    // One tick: sleep up to 1 s, waking for stop signals and child exits.
    for (int i = 0; i < 10 && !g_stop_signal; ++i) std::this_thread::sleep_for(milliseconds(100));
    if (g_stop_signal) {
      stop_reason = g_stop_signal == SIGINT ? "SIGINT" : "SIGTERM";
      break;
    }
    // The replay restarts from its snapshot (the actors re-send what it lacks), the learner from
    // its checkpoint; bad input (exit 2, e.g. a corrupt snapshot set aside) or too many deaths end the run.
    if (replay.reap()) {
      if (!mayRestart(replay)) break;
      std::fprintf(stderr, "; restart %d from its snapshot\n", replay.restarts);
      error = replay.spawn();
      if (!error.ok()) break;
    }
    if (learner.reap()) {
      const uint64_t updates_at_death = u64(readJson(learner.stats_path), "updates");
      if (!mayRestart(learner)) break;
      learner_updates_at_death = std::max(learner_updates_at_death, updates_at_death);
      learner_lost_pending = true;
      const std::string ckpt = (run / "learner" / "checkpoint.bin").string();
      const auto resume_flag = std::find(learner.args.begin(), learner.args.end(), "--resume");
      if (resume_flag != learner.args.end()) learner.args.erase(resume_flag, resume_flag + 2);
      if (fs::exists(ckpt)) learner.args.insert(learner.args.end(), {"--resume", ckpt});
      std::fprintf(stderr, "; restart %d %s\n", learner.restarts, fs::exists(ckpt) ? ("from " + ckpt).c_str() : "from scratch (no checkpoint yet)");
      error = learner.spawn();
      if (!error.ok()) break;
    }
    if (learner_lost_pending && fs::exists(learner.stats_path)) {
      // Updates since the dead learner's last checkpoint (counted from its last stats, <= 1 s old).
      const uint64_t resumed = u64(readJson(learner.stats_path), "resumed_updates");
      learner_lost_updates += learner_updates_at_death - std::min(learner_updates_at_death, resumed);
      learner_updates_at_death = 0;
      learner_lost_pending = false;
    }
    for (auto& a : actors) {
      if (!a.reap()) continue;
      // Keep the dead incarnation's counters, move its stats aside, start a new one.
      const nlohmann::json last = readJson(a.stats_path);
      for (const char* k : {"steps", "published_transitions", "published_batches", "unmatched_transitions", "episodes", "resent_transitions",
                            "retention_dropped_transitions"})
        a.carried[k] = u64(a.carried, k) + u64(last, k);
      fs::rename(a.stats_path, a.stats_path + "." + std::to_string(a.restarts), ec);
      if (a.restarts >= kMaxRestartsPerActor) {
        error = Status(StatusCode::kUnavailable, "poise-" + a.name + " died " + std::to_string(a.restarts + 1) + " times; see " + a.log_path);
        break;
      }
      ++a.restarts;
      std::fprintf(stderr, "\n[poise train] %s exited (%s); restart %d\n", a.name.c_str(), a.howItEnded().c_str(), a.restarts);
      error = a.spawn();
      if (!error.ok()) break;
    }
    if (!error.ok()) break;

    // Progress from the stats files.
    const nlohmann::json rj = readJson(replay.stats_path), lj = readJson(learner.stats_path);
    // A failed snapshot or checkpoint: what the run trains on from here would not survive a crash.
    if (!rj.value("snapshot_error", std::string()).empty()) {
      error = Status(StatusCode::kDataLoss, "poise-replay: snapshot failed: " + rj.value("snapshot_error", std::string()) +
                                                "; the run stopped (training on would not be durable); see " + replay.log_path);
      break;
    }
    if (!lj.value("write_error", std::string()).empty()) {
      error = Status(StatusCode::kDataLoss, "poise-learner: " + lj.value("write_error", std::string()) +
                                                "; the run stopped (training on would not be durable); see " + learner.log_path);
      break;
    }
    // A child whose stats stop changing is hung or stopped, or its run folder is gone.
    for (Child* c : all) {
      if (!c->running()) continue;
      const double age = c->statsAgeS();
      if (age <= kStaleStatsS) continue;
      const bool folder_gone = !fs::exists(run);
      char why[64];
      std::snprintf(why, sizeof why, "%.0f s", age);
      error = Status(StatusCode::kUnavailable,
                     "poise-" + c->name + ": its stats file has not changed for " + why + " (" +
                         (folder_gone ? "the run folder " + run.string() + " is gone" : "hung or stopped; see " + c->log_path) + ")");
      break;
    }
    if (!error.ok()) break;
    // Progress = transitions the replay took in this launch (what the learner can train on), each
    // once across replay restarts; actors may be a DDS queue ahead of it.
    const uint64_t steps = rj.contains("inserted") ? u64(rj, "inserted") - std::min(u64(rj, "inserted"), baseline_inserted) : last_steps;
    const auto now = Clock::now();
    const double dt = std::chrono::duration<double>(now - last_t).count();
    if (dt > 0) steps_per_s = static_cast<double>(steps - std::min(steps, last_steps)) / dt;
    last_steps = steps;
    last_t = now;
    const double elapsed = std::chrono::duration<double>(now - started).count();
    double eta = INFINITY;
    if (cfg.max_minutes > 0) eta = std::min(eta, cfg.max_minutes * 60.0 - elapsed);
    if (cfg.max_steps > 0 && steps_per_s > 0) eta = std::min(eta, static_cast<double>(cfg.max_steps - std::min(steps, cfg.max_steps)) / steps_per_s);
    {
      double mean_version = 0;
      for (auto& a : actors) mean_version += f64(readJson(a.stats_path), "policy_version");
      mean_version /= static_cast<double>(actors.size());
      // The actors' stats can be newer than the learner's (they already act on weights its last
      // stats do not count yet): a lag below zero is that second, not a lag.
      if (u64(lj, "weights_version") > 0)
        actor_lags.push_back(std::max(0.0, static_cast<double>(u64(lj, "weights_version")) - mean_version));
      actor_lag_now = actor_lags.empty() ? 0.0 : actor_lags.back();
    }
    const bool line_due = cfg.progress_in_place || now - last_line >= std::chrono::duration<double>(cfg.progress_every_s);
    if (cfg.progress && line_due) {
      last_line = now;
      int restarts = 0;
      for (auto& a : actors) restarts += a.restarts;
      char accuracy[48] = "acc -";
      if (lj.contains("eval") && lj["eval"].is_object())
        std::snprintf(accuracy, sizeof accuracy, "acc@1cm %.0f%% @5cm %.0f%%", 100.0 * f64(lj["eval"], "success_0.01"),
                      100.0 * f64(lj["eval"], "success_0.05"));
      // In place on a terminal; a whole line every progress_every_s into a log.
      std::fprintf(stderr, cfg.progress_in_place ? "\r[poise train] %s steps  %s steps/s  %.1f upd/s (%s)  replay %s  %s  lag %.0f  weights v%llu  restarts %d  ETA %s   "
                                                 : "[poise train] %s steps  %s steps/s  %.1f upd/s (%s)  replay %s  %s  lag %.0f  weights v%llu  restarts %d  ETA %s\n",
                   fmtCount(static_cast<double>(steps)).c_str(), fmtCount(steps_per_s).c_str(), f64(lj, "updates_per_s"),
                   fmtCount(static_cast<double>(u64(lj, "updates"))).c_str(), fmtCount(static_cast<double>(u64(rj, "size"))).c_str(),
                   accuracy, actor_lag_now, static_cast<unsigned long long>(u64(lj, "weights_version")), restarts,
                   fmtDuration(eta).c_str());
      std::fflush(stderr);
      printed = cfg.progress_in_place;
    }
    if (cfg.max_steps > 0 && steps >= cfg.max_steps) {
      stop_reason = "steps";
      break;
    }
    if (cfg.max_minutes > 0 && elapsed >= cfg.max_minutes * 60.0) {
      stop_reason = "minutes";
      break;
    }
  }
  if (printed) std::fprintf(stderr, "\n");
  if (!error.ok()) stop_reason = "error";

  // Actors first (they flush their last batch and wait for acks), then let the replay take the
  // last in-flight batches (bounded), then learner and replay (final checkpoint, final snapshot).
  // The replay admits everything from here on, so the actors' last batches are not held back by
  // its rate limiter while they flush.
  if (replay.running()) ::kill(replay.pid, SIGUSR1);
  stopAll(actor_ptrs, kActorStopTimeout);
  {
    const auto deadline = Clock::now() + std::chrono::seconds(3);
    while (replay.running() && Clock::now() < deadline) {
      const nlohmann::json rj = readJson(replay.stats_path);
      bool caught_up = rj.contains("per_actor");
      for (size_t i = 0; caught_up && i < actors.size(); ++i) {
        const uint64_t got = receivedThisLaunch(rj, std::to_string(i + 1));
        caught_up = got >= actorTotal(actors[i], readJson(actors[i].stats_path), "published_transitions");
      }
      if (caught_up) break;
      std::this_thread::sleep_for(milliseconds(200));
    }
  }
  stopAll({&learner}, kLearnerStopTimeout);
  stopAll({&replay}, kReplayStopTimeout);
  ::sigaction(SIGINT, &old_int, nullptr);
  ::sigaction(SIGTERM, &old_term, nullptr);

  // Summary from the final stats files (each process writes them on exit).
  const nlohmann::json rj = readJson(replay.stats_path), lj = readJson(learner.stats_path);
  // The final snapshot or checkpoint failed: the stop lost what the run held since the last one.
  if (error.ok() && !rj.value("snapshot_error", std::string()).empty())
    error = Status(StatusCode::kDataLoss, "poise-replay: final snapshot failed: " + rj.value("snapshot_error", std::string()));
  if (error.ok() && !lj.value("write_error", std::string()).empty())
    error = Status(StatusCode::kDataLoss, "poise-learner: " + lj.value("write_error", std::string()));
  if (error.ok() && !fs::exists(run)) error = Status(StatusCode::kDataLoss, "the run folder " + run.string() + " is gone");
  nlohmann::json s;
  s["run_dir"] = run.string();
  s["domain"] = cfg.domain;
  s["stop_reason"] = stop_reason;
  s["error"] = error.ok() ? "" : error.message();
  s["elapsed_s"] = std::chrono::duration<double>(Clock::now() - started).count();
  s["actors"] = nlohmann::json::array();
  uint64_t total_steps = 0;
  for (size_t i = 0; i < actors.size(); ++i) {
    const Child& a = actors[i];
    const nlohmann::json aj = readJson(a.stats_path);
    const std::string id = std::to_string(i + 1);
    nlohmann::json o;
    o["id"] = static_cast<int>(i + 1);
    o["steps"] = actorTotal(a, aj, "steps");
    o["episodes"] = actorTotal(a, aj, "episodes");
    o["transitions_published"] = actorTotal(a, aj, "published_transitions");
    o["transitions_unmatched"] = actorTotal(a, aj, "unmatched_transitions");
    o["transitions_received"] = receivedThisLaunch(rj, id);
    // Published but never taken by the replay (at stop, or lost for good): 0 is the contract.
    o["transitions_lost"] = o["transitions_published"].get<uint64_t>() - std::min(o["transitions_published"].get<uint64_t>(),
                                                                                o["transitions_received"].get<uint64_t>());
    o["transitions_resent"] = actorTotal(a, aj, "resent_transitions");
    o["retention_dropped_transitions"] = actorTotal(a, aj, "retention_dropped_transitions");
    o["final_policy_version"] = u64(aj, "policy_version");
    o["restarts"] = a.restarts;
    o["exit_code"] = a.exit_code;
    if (a.term_signal) o["signal"] = a.signalName();
    o["killed"] = a.killed;
    total_steps += o["steps"].get<uint64_t>();
    s["actors"].push_back(o);
  }
  s["env_steps"] = total_steps;
  s["env_steps_received"] = u64(rj, "inserted") - std::min(u64(rj, "inserted"), baseline_inserted);
  double actor_lag_median = 0;
  if (!actor_lags.empty()) {
    std::nth_element(actor_lags.begin(), actor_lags.begin() + static_cast<long>(actor_lags.size() / 2), actor_lags.end());
    actor_lag_median = actor_lags[actor_lags.size() / 2];
  }
  // Two lags: how many updates behind the learner the actors act (sampled once a second), and how
  // old the sampled experience is (the learner's median over its batches).
  s["actor_policy_lag_median"] = actor_lag_median;
  s["learner"] = {{"updates", u64(lj, "updates")},
                  {"weights_published", u64(lj, "weights_published")},
                  {"weights_version", u64(lj, "weights_version")},
                  {"policy_lag", f64(lj, "policy_lag")},
                  {"policy_lag_median", f64(lj, "policy_lag_median")},
                  {"updates_per_s", f64(lj, "updates_per_s")},
                  {"resumed_from", lj.contains("resumed_from") ? lj["resumed_from"] : nlohmann::json("")},
                  {"critic_loss", f64(lj, "critic_loss")},
                  {"actor_loss", f64(lj, "actor_loss")},
                  {"checkpoint_path", lj.contains("checkpoint_path") ? lj["checkpoint_path"] : nlohmann::json("")},
                  {"checkpoints_written", u64(lj, "checkpoints_written")},
                  {"write_error", lj.value("write_error", std::string())},
                  {"write_failures", u64(lj, "write_failures")},
                  {"restarts", learner.restarts},
                  {"lost_updates", learner_lost_updates},
                  {"exit_code", learner.exit_code},
                  {"signal", learner.signalName()},
                  {"killed", learner.killed}};
  s["replay"] = {{"size", u64(rj, "size")},
                 {"snapshot_error", rj.value("snapshot_error", std::string())},
                 {"snapshot_failures", u64(rj, "snapshot_failures")},
                 {"snapshot_rows", u64(rj, "snapshot_rows")},
                 {"inserted_since_start", u64(rj, "inserted_since_start")},
                 {"rejected", rj.contains("rejected") ? rj["rejected"] : nlohmann::json::object()},
                 {"missing_batches", rj.contains("missing_batches") ? rj["missing_batches"] : nlohmann::json::object()},
                 {"samples_served", u64(rj, "samples_served")},
                 {"restarts", replay.restarts},
                 {"restored_rows", u64(rj, "restored_rows")},
                 {"restore_error", rj.contains("restore_error") ? rj["restore_error"] : nlohmann::json("")},
                 {"snapshot_kept_aside", rj.contains("snapshot_kept_aside") ? rj["snapshot_kept_aside"] : nlohmann::json("")},
                 {"duplicate_batches", u64(rj, "duplicate_batches")},
                 {"nacks", u64(rj, "nacks")},
                 {"rate_limiter", rj.contains("rate_limiter") ? rj["rate_limiter"] : nlohmann::json::object()},
                 {"exit_code", replay.exit_code},
                 {"signal", replay.signalName()},
                 {"killed", replay.killed}};
  // The learner's last evaluation (train.eval_trials trials, Table I measure) of its final policy.
  if (lj.contains("eval") && lj["eval"].is_object()) {
    s["evaluation"] = lj["eval"];
    s["evaluation"]["available"] = true;
  } else {
    s["evaluation"] = {{"available", false}, {"reason", "the learner made no evaluation (no updates, or it did not stop cleanly)"}};
  }
  // What the run hands over: its best evaluated policy, beside the classical base it started from.
  if (lj.contains("result") && lj["result"].is_object()) {
    s["result"] = lj["result"];
    std::fprintf(stderr, "[poise train] result %s: %s\n", lj["result"].value("policy_path", std::string()).c_str(),
                 lj["result"].value("verdict", std::string()).c_str());
  }
  const fs::path final_policy = run / "learner" / "policy.bin";
  s["policy_path"] = fs::exists(final_policy) ? final_policy.string() : "";
  const fs::path best_policy = run / "learner" / "policy_best.bin";  // actor/best_policy.h
  s["best_policy_path"] = fs::exists(best_policy) ? best_policy.string() : "";
  const std::string summary = file("summary.json");
  const Status ws = writeFileAtomically(summary, s.dump(2) + "\n");
  if (!ws.ok()) return error.ok() ? Status(StatusCode::kDataLoss, "summary: " + ws.message()) : Status(error.code(), error.message() + "; summary: " + ws.message());
  if (!error.ok()) return error;
  return summary;
}

}  // namespace poise
