// `poise train` end to end: the launcher (POISE_BIN_DIR/poise) run as a real process with a small
// step budget, then checked through its summary.json and /proc: both actors published and the
// replay received their transitions, the learner updated and the actors ended on learned weights,
// and no poise-replay / poise-learner / poise-actor with the run folder in its command line is
// left. A second test stops the launcher with SIGINT and expects the same clean end.
#include <signal.h>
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
  // share one): 217..231; 232 (Cyclone's highest domain) is the twelve-actor test's own and 0 the
  // killed-replay test's; the DDS integration test uses 40..216, the IK reload test 1..39.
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
  std::vector<std::string> a = args("16000", "3", 0);  // domain 0: no other test's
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

}  // namespace
}  // namespace poise
