// `poise train` end to end: the launcher (POISE_BIN_DIR/poise) run as a real process with a small
// step budget, then checked through its summary.json and /proc: both actors published and the
// replay received their transitions, the learner updated and the actors ended on learned weights,
// and no poise-replay / poise-learner / poise-actor with the run folder in its command line is
// left. A second test stops the launcher with SIGINT and expects the same clean end.
#include <signal.h>
#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "child_process.h"
#include "test_support.h"

namespace poise {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;
using std::chrono::seconds;

// `poise train ...` as a real process.
struct Launcher : test::ChildProcess {
  Launcher(const std::vector<std::string>& args, const std::string& log) : test::ChildProcess("poise", args, log) {}
};
using test::slurp;

// Processes whose command line mentions `needle` and runs one of the service binaries.
std::vector<std::string> leftovers(const std::string& needle) {
  std::vector<std::string> found;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator("/proc", ec)) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string cmd = slurp(e.path().string() + "/cmdline");
    for (char& c : cmd)
      if (c == '\0') c = ' ';
    if (cmd.find(needle) == std::string::npos) continue;
    for (const char* b : {"poise-replay", "poise-learner", "poise-actor"})
      if (cmd.find(b) != std::string::npos) found.push_back(name + ": " + cmd);
  }
  return found;
}

class LauncherTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/poise_launcher_test_XXXXXX";
    ASSERT_NE(::mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    run_ = dir_ + "/run";
  }
  void TearDown() override {
    std::error_code ec;
    if (!HasFailure()) fs::remove_all(dir_, ec);
    else std::fprintf(stderr, "kept %s for inspection\n", dir_.c_str());
  }
  std::vector<std::string> args(const std::string& steps, const std::string& minutes, uint32_t domain,
                                const std::string& actors = "2") const {
    // No actor throttle: the replay's rate limiter paces the actors to the learner (32 sampled
    // rows per inserted row, the preset's batch_size * updates_per_step).
    return {"train", "--actors", actors, "--envs", "1", "--steps", steps, "--minutes", minutes,
            "--domain", std::to_string(domain), "--set", "learner.hidden=32,32", "--set", "learner.batch_size=32",
            "--set", "train.warmup_steps=256", "--out", run_};
  }
  // A domain of its own per test (offsets 0..14, one per test, so two tests side by side never
  // share one): 217..231; 232 (Cyclone's highest domain) is the twelve-actor test's own, 39 the
  // busy-domain test's, 18 and 19 the replay-restart tests'; the DDS integration test uses 40..214
  // and 216, the DDS network test 215, the IK reload tests 20..38. Users' runs without --domain
  // take 0..17 (deploy/cli_train.cpp).
  uint32_t domain(uint32_t offset) const { return 217 + offset; }
  // SIGKILLs `pid` (a child of the running launcher `l`), expects the run to go on to a clean end
  // (exit 0) with `logged` in the launcher's log, and returns the summary (null on failure).
  nlohmann::json killAndFinish(test::ChildProcess& l, pid_t pid, const std::string& logged) {
    EXPECT_GT(pid, 0);
    if (pid <= 0 || ::kill(pid, SIGKILL) != 0) return nullptr;
    EXPECT_TRUE(l.waitExit(seconds(150))) << slurp(dir_ + "/launcher.log");
    EXPECT_TRUE(l.exitedWith(0)) << slurp(dir_ + "/launcher.log");
    EXPECT_NE(slurp(dir_ + "/launcher.log").find(logged), std::string::npos) << slurp(dir_ + "/launcher.log");
    const auto s = summary();
    EXPECT_FALSE(s.is_null()) << slurp(dir_ + "/launcher.log");
    return s;
  }
  nlohmann::json summary() const {
    std::ifstream in(run_ + "/summary.json");
    if (!in) return nullptr;
    try {
      return nlohmann::json::parse(in);
    } catch (...) {
      return nullptr;
    }
  }
  std::string dir_, run_;
};

// Fourteen DDS participants on one host and domain (replay, learner, twelve actors; the launcher
// reads stats files and has none): Cyclone's default MaxAutoParticipantIndex (9) left the
// tenth without a participant index; the shipped config raises it. Every actor publishes, its
// transitions reach the replay, and every process ends cleanly.
TEST_F(LauncherTest, TwelveActorsOnOneHost) {
  // A time limit, not a step budget: on a loaded machine the last actors to start would otherwise
  // find the budget spent before their first batch.
  Launcher l(args("100000000", "0.4", 232, "12"), dir_ + "/launcher.log");  // the only test on domain 232
  ASSERT_GT(l.pid(), 0);
  ASSERT_TRUE(l.waitExit(seconds(150))) << slurp(dir_ + "/launcher.log");
  ASSERT_TRUE(l.exitedWith(0)) << slurp(dir_ + "/launcher.log");
  const auto s = summary();
  ASSERT_FALSE(s.is_null()) << slurp(dir_ + "/launcher.log");
  ASSERT_EQ(s["actors"].size(), 12u);
  for (const auto& a : s["actors"]) {
    EXPECT_GT(a["transitions_published"].get<uint64_t>(), 0u) << a.dump();
    EXPECT_GT(a["transitions_received"].get<uint64_t>(), 0u) << a.dump();
    EXPECT_EQ(a["exit_code"], 0) << a.dump();
    EXPECT_EQ(a["restarts"].get<int>(), 0) << a.dump();
  }
  EXPECT_GT(s["learner"]["updates"].get<uint64_t>(), 0u);
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

TEST_F(LauncherTest, TrainsToStepBudgetAndSummarizes) {
  // 12,000 steps: about 4 s of acting once the rate limiter engages. With 3,000 the budget could
  // run out within ~1 s, while an actor that had received weights was still held by flow control,
  // so it ended without having acted on any (seen once under a parallel CI run); with 6,000, once,
  // with the learner's 16 requests in flight and another test's processes on the other core.
  Launcher l(args("12000", "1", domain(0)), dir_ + "/launcher.log");
  ASSERT_GT(l.pid(), 0);
  ASSERT_TRUE(l.waitExit(seconds(90))) << slurp(dir_ + "/launcher.log");
  ASSERT_TRUE(l.exitedWith(0)) << slurp(dir_ + "/launcher.log");
  const auto s = summary();
  ASSERT_FALSE(s.is_null()) << slurp(dir_ + "/launcher.log");
  EXPECT_EQ(s["stop_reason"], "steps");
  ASSERT_EQ(s["actors"].size(), 2u);
  for (const auto& a : s["actors"]) {
    const uint64_t published = a["transitions_published"], received = a["transitions_received"], unmatched = a["transitions_unmatched"];
    EXPECT_GT(published, 0u) << a.dump();
    // An actor publishes only once its replay is matched: every published transition arrives.
    EXPECT_EQ(received, published) << a.dump();
    EXPECT_EQ(unmatched, 0u) << a.dump();
    EXPECT_EQ(a["transitions_lost"].get<uint64_t>(), 0u) << a.dump();
    EXPECT_GT(a["final_policy_version"].get<uint64_t>(), 0u) << a.dump();
    EXPECT_EQ(a["exit_code"], 0) << a.dump();
    EXPECT_FALSE(a["killed"].get<bool>());
  }
  EXPECT_GT(s["learner"]["updates"].get<uint64_t>(), 0u);
  EXPECT_GT(s["learner"]["weights_published"].get<uint64_t>(), 0u);
  EXPECT_FALSE(s["learner"]["checkpoint_path"].get<std::string>().empty());
  EXPECT_EQ(s["learner"]["exit_code"], 0);
  EXPECT_EQ(s["replay"]["exit_code"], 0);
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
  // The learner's final evaluation and policy are in the summary.
  ASSERT_TRUE(s["evaluation"]["available"].get<bool>()) << s.dump();
  EXPECT_GE(s["evaluation"]["success_0.05"].get<double>(), 0.0);
  EXPECT_TRUE(fs::exists(s["policy_path"].get<std::string>())) << s.dump();
  // Its one evaluation is the run's best so far (actor/best_policy.h), kept beside the final policy.
  EXPECT_TRUE(fs::exists(s["best_policy_path"].get<std::string>())) << s.dump();
  EXPECT_EQ(s["evaluation"]["best_env_steps"], s["evaluation"]["env_steps"]) << s.dump();
  // What the run hands over, beside the classical base it started from on the same trials.
  ASSERT_TRUE(s.contains("result")) << s.dump();
  const auto& r = s["result"];
  EXPECT_EQ(r["policy_path"], s["best_policy_path"]) << r.dump();
  EXPECT_GE(r["base_success"].get<double>(), 0.0);
  EXPECT_LE(r["base_success"].get<double>(), 1.0);
  EXPECT_EQ(r["beats_base"].get<bool>(), r["success"].get<double>() > r["base_success"].get<double>()) << r.dump();
  EXPECT_NE(r["verdict"].get<std::string>().find("classical base"), std::string::npos) << r.dump();
  EXPECT_GT(s["replay"]["rate_limiter"]["samples_per_insert"].get<double>(), 0.0) << s.dump();
}

TEST_F(LauncherTest, ResumeContinuesTheRun) {
  {
    Launcher first(args("2000", "1", domain(1)), dir_ + "/launcher1.log");
    ASSERT_TRUE(first.waitExit(seconds(90))) << slurp(dir_ + "/launcher1.log");
    ASSERT_TRUE(first.exitedWith(0)) << slurp(dir_ + "/launcher1.log");
  }
  const auto s1 = summary();
  ASSERT_FALSE(s1.is_null());
  std::vector<std::string> again = args("2000", "1", domain(1));
  again.push_back("--resume");
  Launcher second(again, dir_ + "/launcher2.log");
  ASSERT_TRUE(second.waitExit(seconds(90))) << slurp(dir_ + "/launcher2.log");
  ASSERT_TRUE(second.exitedWith(0)) << slurp(dir_ + "/launcher2.log");
  const auto s2 = summary();
  ASSERT_FALSE(s2.is_null());
  EXPECT_EQ(s2["learner"]["resumed_from"].get<std::string>(), run_ + "/learner/checkpoint.bin") << s2.dump();
  // Counters continue: more updates and newer weights than the first run ended with.
  EXPECT_GT(s2["learner"]["updates"].get<uint64_t>(), s1["learner"]["updates"].get<uint64_t>()) << s2.dump();
  EXPECT_GT(s2["learner"]["weights_version"].get<uint64_t>(), s1["learner"]["weights_version"].get<uint64_t>()) << s2.dump();
  // The replay came back with the first run's experience, and the resumed actors lost nothing
  // (they waited for this launch's replay, not for the earlier launch's stats files).
  std::ifstream in(run_ + "/replay.json");
  const auto rj = nlohmann::json::parse(in, nullptr, false);
  EXPECT_GT(rj["restored_rows"].get<uint64_t>(), 1000u) << rj.dump();
  for (const auto& a : s2["actors"]) {
    EXPECT_GT(a["transitions_published"].get<uint64_t>(), 0u) << a.dump();
    EXPECT_EQ(a["transitions_received"], a["transitions_published"]) << a.dump();
    EXPECT_EQ(a["transitions_lost"].get<uint64_t>(), 0u) << a.dump();
  }
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

TEST_F(LauncherTest, ResumeWithoutACheckpointIsAnError) {
  std::vector<std::string> a = args("100", "1", domain(2));
  a.push_back("--resume");
  Launcher l(a, dir_ + "/launcher.log");
  ASSERT_TRUE(l.waitExit(seconds(30)));
  EXPECT_TRUE(l.exitedWith(2)) << slurp(dir_ + "/launcher.log");
  EXPECT_NE(slurp(dir_ + "/launcher.log").find("--resume"), std::string::npos) << slurp(dir_ + "/launcher.log");
}

// The pid of the run's one process running `binary` (0 when there is none, or several).
pid_t onlyPid(const std::string& run, const std::string& binary) {
  std::vector<std::string> found;
  for (const std::string& p : leftovers(run))
    if (p.find(binary + " ") != std::string::npos) found.push_back(p.substr(0, p.find(':')));
  return found.size() == 1 ? static_cast<pid_t>(std::stoi(found[0])) : 0;
}

// Waits (bounded) until the stats file at `path` satisfies pred.
bool waitForStats(const std::string& path, seconds timeout, const std::function<bool(const nlohmann::json&)>& pred) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    std::ifstream in(path);
    const auto j = nlohmann::json::parse(in, nullptr, false);
    if (j.is_object() && pred(j)) return true;
    std::this_thread::sleep_for(milliseconds(100));
  }
  return false;
}

// Every actor's transitions arrived, each once: published = received, none lost.
void expectNothingLost(const nlohmann::json& s) {
  ASSERT_FALSE(s["actors"].empty()) << s.dump();
  for (const auto& a : s["actors"]) {
    EXPECT_GT(a["transitions_published"].get<uint64_t>(), 0u) << a.dump();
    EXPECT_EQ(a["transitions_received"], a["transitions_published"]) << a.dump();
    EXPECT_EQ(a["transitions_lost"].get<uint64_t>(), 0u) << a.dump();
  }
  for (const auto& [id, n] : s["replay"]["missing_batches"].items()) EXPECT_EQ(n.get<uint64_t>(), 0u) << id << " " << s.dump();
}

// kill -9 of the replay mid-run: the launcher restarts it (logged by the signal's name), it
// restores its snapshot, the actors re-send what it lacks, and the run reaches its budget with
// every published transition received once. A short lease, so DDS lets go of the dead replay
// (whose unacknowledged batches hold the actors' writers) within seconds.
TEST_F(LauncherTest, ReplayKilledMidRunRestartsAndLosesNothing) {
  std::vector<std::string> a = args("16000", "3", 19);  // domain 19: no other test's
  a.insert(a.end(), {"--set", "server.snapshot_every_s=2", "--set", "dds.lease_duration_s=5"});
  Launcher l(a, dir_ + "/launcher.log");
  ASSERT_TRUE(waitForStats(run_ + "/replay.json", seconds(60), [](const nlohmann::json& j) {
    return j.value("inserted", uint64_t{0}) > 3000 && j.value("snapshot_rows", uint64_t{0}) > 1000;
  })) << slurp(dir_ + "/launcher.log");
  const auto s = killAndFinish(l, onlyPid(run_, "poise-replay"), "poise-replay exited unexpectedly (signal SIGKILL); restart 1");
  ASSERT_FALSE(s.is_null());
  EXPECT_EQ(s["stop_reason"], "steps") << s.dump();
  EXPECT_EQ(s["replay"]["restarts"], 1) << s.dump();
  EXPECT_GT(s["replay"]["restored_rows"].get<uint64_t>(), 0u) << s.dump() << slurp(run_ + "/replay.log");
  expectNothingLost(s);
  EXPECT_GE(s["env_steps_received"].get<uint64_t>(), 16000u) << s.dump();
  EXPECT_TRUE(fs::exists(s["policy_path"].get<std::string>())) << s.dump();
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// kill -9 of the replay 6 s after its snapshot: the learner trained on the rows sampled since
// then, and the actors re-send the rows received since then. The restarted replay's rate limiter
// must count those samples (its PATH.sampled file), or it grants them again: the learner's
// updates would outrun the samples-per-insert budget (seen: 90,329 updates on 62,016 rows).
TEST_F(LauncherTest, ReplayRestartDoesNotGrantTheSameSamplesTwice) {
  std::vector<std::string> a = args("100000000", "3", 18);  // domain 18: no other test's
  a.insert(a.end(), {"--set", "server.snapshot_every_s=10", "--set", "dds.lease_duration_s=5"});
  Launcher l(a, dir_ + "/launcher.log");
  ASSERT_TRUE(waitForStats(run_ + "/replay.json", seconds(90), [](const nlohmann::json& j) {
    return j.value("snapshots_written", uint64_t{0}) >= 1 && j.value("inserted", uint64_t{0}) > 2000;
  })) << slurp(dir_ + "/launcher.log");
  std::this_thread::sleep_for(seconds(6));
  const nlohmann::json before = nlohmann::json::parse(slurp(run_ + "/replay.json"), nullptr, false);
  ASSERT_EQ(before.value("snapshots_written", uint64_t{0}), 1u) << "the kill must come between two snapshots";
  const uint64_t sampled_at_kill = before["rate_limiter"]["sampled"].get<uint64_t>();
  ASSERT_EQ(::kill(onlyPid(run_, "poise-replay"), SIGKILL), 0);
  // The restarted replay's stats (the first incarnation restored nothing).
  ASSERT_TRUE(waitForStats(run_ + "/replay.json", seconds(90), [](const nlohmann::json& j) { return j.value("restored_rows", uint64_t{0}) > 0; }))
      << slurp(dir_ + "/launcher.log");
  const nlohmann::json after = nlohmann::json::parse(slurp(run_ + "/replay.json"), nullptr, false);
  // The restored count is the one at the kill, not the snapshot's 6 s older one (the count file
  // is written just before the stats that said sampled_at_kill: a few batches may lie between).
  EXPECT_GE(after["restored_sampled"].get<uint64_t>() + 64 * 32, sampled_at_kill) << after.dump();
  EXPECT_GT(after["restored_sampled"].get<uint64_t>(), after["rate_limiter"]["sampled"].get<uint64_t>() / 2) << after.dump();
  ::kill(l.pid(), SIGINT);
  ASSERT_TRUE(l.waitExit(seconds(120))) << slurp(dir_ + "/launcher.log");
  EXPECT_TRUE(l.exitedWith(0)) << slurp(dir_ + "/launcher.log");
  const auto s = summary();
  ASSERT_FALSE(s.is_null());
  // Every update the learner made was granted once: its samples are within the limiter's count
  // plus what was in flight (16 requests of 32 rows) and two seconds of updates (the count is
  // written once a second). Without the count the excess is the 6 s since the snapshot.
  const uint64_t updates = s["learner"]["updates"].get<uint64_t>();
  const uint64_t learner_rows = updates * 32;
  const uint64_t granted = s["replay"]["rate_limiter"]["sampled"].get<uint64_t>();
  const double updates_per_s = static_cast<double>(updates) / s["elapsed_s"].get<double>();
  const uint64_t slack = 16 * 32 + static_cast<uint64_t>(2.0 * updates_per_s * 32);
  EXPECT_LE(learner_rows, granted + slack) << s.dump();
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// kill -9 of an actor mid-run: restarted as a new stream (restarts 1), its counters carried over;
// every transition any incarnation published reached the replay (the dead one's last second may
// be received without being in its last stats file, so received >= published), none lost.
TEST_F(LauncherTest, ActorKilledMidRunIsRestartedAndLosesNothing) {
  Launcher l(args("16000", "3", domain(9)), dir_ + "/launcher.log");
  ASSERT_TRUE(waitForStats(run_ + "/actor1.json", seconds(60),
                           [](const nlohmann::json& j) { return j.value("published_transitions", uint64_t{0}) > 2000; }))
      << slurp(dir_ + "/launcher.log");
  std::vector<std::string> actor1;
  for (const std::string& p : leftovers(run_))
    if (p.find("poise-actor --id 1 ") != std::string::npos) actor1.push_back(p.substr(0, p.find(':')));
  ASSERT_EQ(actor1.size(), 1u);
  const auto s = killAndFinish(l, static_cast<pid_t>(std::stoi(actor1[0])), "actor1 exited (signal SIGKILL); restart 1");
  ASSERT_FALSE(s.is_null());
  EXPECT_EQ(s["actors"][0]["restarts"], 1) << s.dump();
  for (const auto& a : s["actors"]) {
    EXPECT_GE(a["transitions_received"].get<uint64_t>(), a["transitions_published"].get<uint64_t>()) << a.dump();
    EXPECT_EQ(a["transitions_lost"].get<uint64_t>(), 0u) << a.dump();
  }
  for (const auto& [id, n] : s["replay"]["missing_batches"].items()) EXPECT_EQ(n.get<uint64_t>(), 0u) << id << " " << s.dump();
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// kill -9 of the learner after its first checkpoint: restarted from it (--resume), updates go
// on, the summary counts the restart and the updates lost, and the run ends with a policy and an
// evaluation; no transition is lost meanwhile.
TEST_F(LauncherTest, LearnerKilledMidRunResumesFromItsCheckpoint) {
  std::vector<std::string> a = args("24000", "3", domain(7));
  a.insert(a.end(), {"--set", "dds.lease_duration_s=5"});
  Launcher l(a, dir_ + "/launcher.log");
  ASSERT_TRUE(waitForStats(run_ + "/learner.json", seconds(90),
                           [](const nlohmann::json& j) { return j.value("checkpoints_written", uint64_t{0}) > 0; }))
      << slurp(dir_ + "/launcher.log");
  const auto s = killAndFinish(l, onlyPid(run_, "poise-learner"), "poise-learner exited unexpectedly (signal SIGKILL); restart 1 from");
  ASSERT_FALSE(s.is_null());
  EXPECT_EQ(s["learner"]["restarts"], 1) << s.dump();
  EXPECT_EQ(s["learner"]["resumed_from"].get<std::string>(), run_ + "/learner/checkpoint.bin") << s.dump();
  EXPECT_GE(s["learner"]["lost_updates"].get<uint64_t>(), 0u);
  EXPECT_GT(s["learner"]["updates"].get<uint64_t>(), 5000u) << s.dump();
  ASSERT_TRUE(s["evaluation"]["available"].get<bool>()) << s.dump();
  EXPECT_TRUE(fs::exists(s["policy_path"].get<std::string>())) << s.dump();
  expectNothingLost(s);
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// One flipped byte in the snapshot, then in the checkpoint: each resume fails loudly (exit 3, a
// child that could not start, naming the check and the kept file), and the bad file is kept
// aside, byte for byte, never overwritten.
TEST_F(LauncherTest, CorruptSnapshotOrCheckpointIsKeptAndTheResumeFails) {
  {
    Launcher first(args("2000", "1", domain(8)), dir_ + "/launcher1.log");
    ASSERT_TRUE(first.waitExit(seconds(90))) << slurp(dir_ + "/launcher1.log");
    ASSERT_TRUE(first.exitedWith(0)) << slurp(dir_ + "/launcher1.log");
  }
  auto flipByte = [](const std::string& path) {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(0, std::ios::end);
    const std::streamoff mid = f.tellg() / 2;
    f.seekg(mid);
    char c = 0;
    f.read(&c, 1);
    c = static_cast<char>(c ^ 0x5a);
    f.seekp(mid);
    f.write(&c, 1);
  };
  auto keptAs = [](const std::string& path) {
    std::vector<std::string> kept;
    for (const auto& e : fs::directory_iterator(fs::path(path).parent_path()))
      if (e.path().string().rfind(path + ".bad-", 0) == 0) kept.push_back(e.path().string());
    return kept;
  };
  std::vector<std::string> resume = args("2000", "1", domain(8));
  resume.push_back("--resume");
  const std::string snap = run_ + "/replay.snap", ckpt = run_ + "/learner/checkpoint.bin";
  fs::copy_file(snap, dir_ + "/good.snap");
  const std::string good_snap = slurp(snap);
  flipByte(snap);
  const std::string bad_snap = slurp(snap);
  {
    Launcher second(resume, dir_ + "/launcher2.log");
    ASSERT_TRUE(second.waitExit(seconds(60))) << slurp(dir_ + "/launcher2.log");
    EXPECT_TRUE(second.exitedWith(3)) << slurp(dir_ + "/launcher2.log");
    const std::string log = slurp(dir_ + "/launcher2.log");
    EXPECT_NE(log.find("poise-replay exited at start (code 2)"), std::string::npos) << log;
    EXPECT_NE(log.find("checksum"), std::string::npos) << log;
    const auto kept = keptAs(snap);
    ASSERT_EQ(kept.size(), 1u) << log;
    EXPECT_NE(log.find(kept[0]), std::string::npos) << log;
    EXPECT_EQ(slurp(kept[0]), bad_snap);
    EXPECT_FALSE(fs::exists(snap));
    EXPECT_FALSE(summary().is_null());
  }
  fs::copy_file(dir_ + "/good.snap", snap);
  flipByte(ckpt);
  const std::string bad_ckpt = slurp(ckpt);
  {
    Launcher third(resume, dir_ + "/launcher3.log");
    ASSERT_TRUE(third.waitExit(seconds(90))) << slurp(dir_ + "/launcher3.log");
    EXPECT_TRUE(third.exitedWith(3)) << slurp(dir_ + "/launcher3.log");
    const std::string log = slurp(dir_ + "/launcher3.log");
    EXPECT_NE(log.find("poise-learner exited at start (code 2)"), std::string::npos) << log;
    const auto kept = keptAs(ckpt);
    ASSERT_EQ(kept.size(), 1u) << log;
    EXPECT_NE(log.find(kept[0]), std::string::npos) << log;
    EXPECT_EQ(slurp(kept[0]), bad_ckpt);
    EXPECT_EQ(slurp(snap), good_snap) << "the replay's snapshot must survive the failed start";
  }
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// The children inherit CYCLONEDDS_URI (the launcher no longer clears it): a URI naming an
// interface this host lacks makes the replay fail at start, and the run ends with that error.
TEST_F(LauncherTest, ChildrenHonourCycloneddsUri) {
  const std::string xml = dir_ + "/cyclone.xml";
  {
    std::ofstream f(xml);
    f << "<CycloneDDS><Domain Id=\"any\"><General><Interfaces><NetworkInterface name=\"poise_no_such_if\"/></Interfaces>"
         "</General></Domain></CycloneDDS>";
  }
  ::setenv("CYCLONEDDS_URI", ("file://" + xml).c_str(), 1);
  Launcher l(args("100", "1", domain(3)), dir_ + "/launcher.log");
  ::unsetenv("CYCLONEDDS_URI");
  ASSERT_TRUE(l.waitExit(seconds(60))) << slurp(dir_ + "/launcher.log");
  EXPECT_FALSE(l.exitedWith(0)) << slurp(dir_ + "/launcher.log");
  EXPECT_NE(slurp(run_ + "/replay.log").find("poise_no_such_if"), std::string::npos) << slurp(run_ + "/replay.log");
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// Network flags: a malformed peer list is refused before anything starts, naming the field; valid
// ones reach every process (each logs the network its participant uses) and the run trains.
TEST_F(LauncherTest, NetworkFlagsAreCheckedAndForwarded) {
  std::vector<std::string> bad = args("100", "1", domain(4));
  bad.insert(bad.end(), {"--dds-peers", "127.0.0.1,10.0.0.300"});
  Launcher refused(bad, dir_ + "/refused.log");
  ASSERT_TRUE(refused.waitExit(seconds(30)));
  EXPECT_TRUE(refused.exitedWith(2)) << slurp(dir_ + "/refused.log");
  EXPECT_NE(slurp(dir_ + "/refused.log").find("dds.peers: '10.0.0.300'"), std::string::npos) << slurp(dir_ + "/refused.log");
  EXPECT_FALSE(fs::exists(run_ + "/replay.log"));
  std::vector<std::string> good = args("3000", "1", domain(4));
  good.insert(good.end(), {"--dds-interface", "lo", "--set", "dds.lease_duration_s=30"});
  Launcher l(good, dir_ + "/launcher.log");
  ASSERT_TRUE(l.waitExit(seconds(90))) << slurp(dir_ + "/launcher.log");
  EXPECT_TRUE(l.exitedWith(0)) << slurp(dir_ + "/launcher.log");
  for (const char* child : {"/replay.log", "/learner.log", "/actor1.log", "/actor2.log"})
    EXPECT_NE(slurp(run_ + child).find("interface lo, peers 127.0.0.1, lease 30 s"), std::string::npos) << child << ": " << slurp(run_ + child);
  const auto s = summary();
  ASSERT_FALSE(s.is_null()) << slurp(dir_ + "/launcher.log");
  EXPECT_GT(s["learner"]["updates"].get<uint64_t>(), 0u);
}

TEST_F(LauncherTest, SigintStopsEverythingAndSummarizes) {
  Launcher l(args("100000000", "10", domain(5)), dir_ + "/launcher.log");
  ASSERT_GT(l.pid(), 0);
  std::this_thread::sleep_for(seconds(5));
  // While it runs, `poise stats` on the same domain summarises every process from its heartbeats.
  test::ChildProcess stats("poise", {"stats", "--domain", std::to_string(domain(5)), "--seconds", "3", "--out", dir_ + "/stats.json"},
                           dir_ + "/stats.log");
  ASSERT_TRUE(stats.waitExit(seconds(30))) << slurp(dir_ + "/stats.log");
  EXPECT_TRUE(stats.exitedWith(0)) << slurp(dir_ + "/stats.log");
  {
    std::ifstream in(dir_ + "/stats.json");
    const nlohmann::json st = nlohmann::json::parse(in, nullptr, false);
    ASSERT_TRUE(st.is_object()) << slurp(dir_ + "/stats.log");
    EXPECT_EQ(st["replay"].size(), 1u) << st.dump();
    EXPECT_EQ(st["learner"].size(), 1u) << st.dump();
    EXPECT_EQ(st["actors"].size(), 2u) << st.dump();
    for (const auto& [id, a] : st["accounting"].items()) EXPECT_GT(a["published"].get<uint64_t>(), 0u) << id << " " << st.dump();
  }
  ASSERT_FALSE(l.waitExit(milliseconds(1))) << slurp(dir_ + "/launcher.log");
  ::kill(l.pid(), SIGINT);
  ASSERT_TRUE(l.waitExit(seconds(15))) << slurp(dir_ + "/launcher.log");
  EXPECT_TRUE(l.exitedWith(0)) << slurp(dir_ + "/launcher.log");
  const auto s = summary();
  ASSERT_FALSE(s.is_null()) << slurp(dir_ + "/launcher.log");
  EXPECT_EQ(s["stop_reason"], "SIGINT");
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// Ctrl-C while the learner is still loading (it reports its first stats only once LibTorch and
// its networks are up, seconds on this machine) is a stop, not a start-up failure. Found when a
// loaded machine stretched the start-up past the test above's 5 s and the run ended "no stats".
TEST_F(LauncherTest, SigintDuringStartUpIsAStopNotAnError) {
  Launcher l(args("100000000", "10", domain(6)), dir_ + "/launcher.log");
  ASSERT_GT(l.pid(), 0);
  // The replay reports first; the learner then needs seconds: stop in between.
  const auto deadline = std::chrono::steady_clock::now() + seconds(30);
  while (!fs::exists(run_ + "/replay.json") && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(milliseconds(10));
  ASSERT_TRUE(fs::exists(run_ + "/replay.json")) << slurp(dir_ + "/launcher.log");
  ASSERT_FALSE(fs::exists(run_ + "/learner.json")) << "the learner reported before the stop: this test needs it still loading";
  ::kill(l.pid(), SIGINT);
  ASSERT_TRUE(l.waitExit(seconds(15))) << slurp(dir_ + "/launcher.log");
  EXPECT_TRUE(l.exitedWith(0)) << slurp(dir_ + "/launcher.log");
  const auto s = summary();
  ASSERT_FALSE(s.is_null()) << slurp(dir_ + "/launcher.log");
  EXPECT_EQ(s["stop_reason"], "SIGINT") << s.dump();
  EXPECT_EQ(s["error"], "") << s.dump();
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// A run folder that already holds a run: refused without --resume (exit 2, naming the file and
// both ways on), started over with --overwrite (the old files gone, the new run complete).
TEST_F(LauncherTest, EarlierRunIsRefusedUnlessResumedOrOverwritten) {
  fs::create_directories(run_ + "/learner");
  { std::ofstream(run_ + "/learner/evals.csv") << "env_steps\n"; }
  { std::ofstream(run_ + "/summary.json") << "{\"stale\": true}\n"; }
  {
    Launcher l(args("3000", "1", domain(10)), dir_ + "/launcher1.log");
    ASSERT_TRUE(l.waitExit(seconds(30)));
    EXPECT_TRUE(l.exitedWith(2)) << slurp(dir_ + "/launcher1.log");
    const std::string log = slurp(dir_ + "/launcher1.log");
    EXPECT_NE(log.find("holds an earlier run (learner)"), std::string::npos) << log;
    EXPECT_NE(log.find("--resume"), std::string::npos) << log;
    EXPECT_NE(log.find("--overwrite"), std::string::npos) << log;
    EXPECT_TRUE(fs::exists(run_ + "/summary.json")) << "a refusal deletes nothing";
  }
  std::vector<std::string> over = args("3000", "1", domain(10));
  over.push_back("--overwrite");
  Launcher l(over, dir_ + "/launcher2.log");
  ASSERT_TRUE(l.waitExit(seconds(90))) << slurp(dir_ + "/launcher2.log");
  ASSERT_TRUE(l.exitedWith(0)) << slurp(dir_ + "/launcher2.log");
  const auto s = summary();
  ASSERT_FALSE(s.is_null());
  EXPECT_FALSE(s.contains("stale")) << s.dump();
  // The old evals.csv was deleted, not appended to: one header line, this run's rows.
  const std::string evals = slurp(run_ + "/learner/evals.csv");
  EXPECT_EQ(evals.find("env_steps\n"), std::string::npos) << evals;
  EXPECT_NE(evals.find("q_p99"), std::string::npos) << evals;
  // Not a terminal: whole progress lines, no carriage returns.
  EXPECT_EQ(slurp(dir_ + "/launcher2.log").find('\r'), std::string::npos);
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// --resume needs the replay's snapshot as well as the checkpoint: without it every transition
// of the run would be gone, silently.
TEST_F(LauncherTest, ResumeWithoutTheSnapshotIsAnError) {
  fs::create_directories(run_ + "/learner");
  { std::ofstream(run_ + "/learner/checkpoint.bin") << "x"; }
  std::vector<std::string> a = args("100", "1", domain(11));
  a.push_back("--resume");
  Launcher l(a, dir_ + "/launcher.log");
  ASSERT_TRUE(l.waitExit(seconds(30)));
  EXPECT_TRUE(l.exitedWith(2)) << slurp(dir_ + "/launcher.log");
  EXPECT_NE(slurp(dir_ + "/launcher.log").find("no replay snapshot at " + run_ + "/replay.snap"), std::string::npos)
      << slurp(dir_ + "/launcher.log");
}

// A tmpfs mounted at `path` (size, options), unmounted by the destructor. Needs root: ok() says.
struct Tmpfs {
  Tmpfs(const std::string& path, const std::string& options) : path(path) {
    fs::create_directories(path);
    mounted = ::mount("tmpfs", path.c_str(), "tmpfs", 0, options.c_str()) == 0;
  }
  ~Tmpfs() {
    if (mounted) ::umount2(path.c_str(), MNT_DETACH);
  }
  std::string path;
  bool mounted = false;
};

// --out on a full disk: the replay's snapshots fail, the launcher stops the run (exit 3) naming
// the snapshot, and the summary (if it fits) carries the error: never exit 0 with error "".
TEST_F(LauncherTest, FailedSnapshotOnAFullDiskStopsTheRunWithAnError) {
  Tmpfs small(dir_ + "/small", "size=2m");
  if (!small.mounted) GTEST_SKIP() << "mounting a tmpfs needs root";
  run_ = small.path + "/run";
  std::vector<std::string> a = args("100000000", "2", domain(12));
  a.insert(a.end(), {"--set", "server.snapshot_every_s=2"});
  Launcher l(a, dir_ + "/launcher.log");
  ASSERT_TRUE(l.waitExit(seconds(120))) << slurp(dir_ + "/launcher.log");
  const std::string log = slurp(dir_ + "/launcher.log");
  EXPECT_TRUE(l.exitedWith(3)) << log;
  EXPECT_NE(log.find("snapshot failed"), std::string::npos) << log;
  const auto s = summary();
  if (!s.is_null()) {
    EXPECT_NE(s["error"].get<std::string>(), "") << s.dump();
    EXPECT_EQ(s["stop_reason"], "error") << s.dump();
  }
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// A read-only --out is refused at start, in one line, before any process starts.
TEST_F(LauncherTest, ReadOnlyOutIsRefusedAtStart) {
  Tmpfs ro(dir_ + "/ro", "ro,size=1m");
  if (!ro.mounted) GTEST_SKIP() << "mounting a tmpfs needs root";
  run_ = ro.path;
  Launcher l(args("1000", "1", domain(13)), dir_ + "/launcher.log");
  ASSERT_TRUE(l.waitExit(seconds(30)));
  EXPECT_TRUE(l.exitedWith(2)) << slurp(dir_ + "/launcher.log");
  EXPECT_NE(slurp(dir_ + "/launcher.log").find("is not writable"), std::string::npos) << slurp(dir_ + "/launcher.log");
}

// The run folder deleted under a running launcher: its children's stats stop changing, and
// within the stale bound the launcher names the fault and exits 3 (it used to show the last
// step count for minutes).
TEST_F(LauncherTest, DeletedRunFolderIsAFaultTheLauncherNames) {
  Launcher l(args("100000000", "5", domain(14)), dir_ + "/launcher.log");
  // Running: the actors start only once the launcher has seen the learner's first stats.
  ASSERT_TRUE(waitForStats(run_ + "/actor1.json", seconds(90), [](const nlohmann::json& j) { return j.contains("steps"); }))
      << slurp(dir_ + "/launcher.log");
  // Moved out of reach in one step (a recursive delete races the children's new files); the
  // folder is gone from where the run writes, as after an `rm -rf`.
  std::error_code ec;
  fs::rename(run_, dir_ + "/deleted", ec);
  ASSERT_FALSE(ec) << ec.message();
  fs::remove_all(dir_ + "/deleted", ec);
  ASSERT_TRUE(l.waitExit(seconds(30 + 90))) << slurp(dir_ + "/launcher.log");
  const std::string log = slurp(dir_ + "/launcher.log");
  EXPECT_TRUE(l.exitedWith(3)) << log;
  EXPECT_NE(log.find("has not changed for"), std::string::npos) << log;
  EXPECT_NE(log.find("is gone"), std::string::npos) << log;
  EXPECT_TRUE(leftovers(run_).empty()) << leftovers(run_).front();
}

// A busy --domain given explicitly is refused (exit 2, naming it) instead of mixing two runs.
TEST_F(LauncherTest, ExplicitBusyDomainIsRefused) {
  constexpr uint32_t kBusyDomain = 39;
  Launcher first(args("100000000", "2", kBusyDomain), dir_ + "/launcher1.log");
  ASSERT_TRUE(waitForStats(run_ + "/replay.json", seconds(30), [](const nlohmann::json& j) { return j.contains("inserted"); }))
      << slurp(dir_ + "/launcher1.log");
  std::vector<std::string> a = args("1000", "1", kBusyDomain);
  a.back() = dir_ + "/second";
  Launcher second(a, dir_ + "/launcher2.log");
  ASSERT_TRUE(second.waitExit(seconds(30)));
  EXPECT_TRUE(second.exitedWith(2)) << slurp(dir_ + "/launcher2.log");
  EXPECT_NE(slurp(dir_ + "/launcher2.log").find("--domain " + std::to_string(kBusyDomain) + ": "), std::string::npos)
      << slurp(dir_ + "/launcher2.log");
  ::kill(first.pid(), SIGINT);
  ASSERT_TRUE(first.waitExit(seconds(60))) << slurp(dir_ + "/launcher1.log");
  EXPECT_TRUE(first.exitedWith(0)) << slurp(dir_ + "/launcher1.log");
}

}  // namespace
}  // namespace poise
