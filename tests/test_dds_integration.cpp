// Integration of the distributed service's first slice with real processes: poise-replay and
// poise-actor started from POISE_BIN_DIR on a DDS domain of their own (loopback), checked through
// their stats files and the DDS topics, stopped with SIGTERM. Every child must exit by itself
// within its timeout; one that needs SIGKILL fails the test (and is killed and reaped anyway).
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "actor/policy.h"
#include "actor/policy_wire.h"
#include "common/environment.h"
#include "proto/dds_transport.h"
#include "proto/wire_convert.h"
#include "replay/replay_buffer.h"
#include "child_process.h"
#include "test_support.h"

namespace poise {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using std::chrono::seconds;

using Child = test::ChildProcess;

nlohmann::json readJson(const std::string& path) {
  std::ifstream in(path);
  if (!in) return nullptr;
  try {
    return nlohmann::json::parse(in);
  } catch (...) {
    return nullptr;
  }
}

// Re-reads `path` until pred(json) holds or the timeout passes; returns the last json read.
// (Files are written once a second by the processes: this is a bounded check, not a data path.)
nlohmann::json waitForJson(const std::string& path, milliseconds timeout, const std::function<bool(const nlohmann::json&)>& pred) {
  const auto deadline = Clock::now() + timeout;
  nlohmann::json j;
  for (;;) {
    j = readJson(path);
    if (!j.is_null() && pred(j)) return j;
    if (Clock::now() > deadline) return j;
    std::this_thread::sleep_for(milliseconds(100));
  }
}

uint64_t count(const nlohmann::json& j, const char* field, const std::string& key) {
  if (j.is_null() || !j.contains(field) || !j[field].contains(key)) return 0;
  return j[field][key].get<uint64_t>();
}

// Plays the replay's flow control for an actor read straight off DDS: FlowControl{admit} of one
// fingerprint every 100 ms on its own thread (an actor publishes only while it hears its replay).
class FlowPublisher {
 public:
  FlowPublisher(dds::Participant& participant, uint64_t fingerprint) : fingerprint_(fingerprint) {
    auto w = dds::Writer::create<poise_wire_FlowControl>(participant);
    EXPECT_TRUE(w.ok()) << w.status().message();
    if (!w.ok()) return;
    writer_ = std::move(w).value();
    thread_ = std::thread([this] {
      wire::FlowInfo info;
      info.replay_instance = 0x7e57;
      while (!stop_.load()) {
        poise_wire_FlowControl msg;
        wire::flowToWire(info, fingerprint_, &msg);
        (void)writer_->write(&msg);
        ++info.sequence_number;
        std::this_thread::sleep_for(milliseconds(100));
      }
    });
  }
  ~FlowPublisher() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }

 private:
  uint64_t fingerprint_;
  std::unique_ptr<dds::Writer> writer_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

class DdsIntegration : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/poise_dds_test_XXXXXX";
    ASSERT_NE(::mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    model_ = test::defaultRobot();
    ASSERT_TRUE(model_);
    A_ = model_->numActuated();
    S_ = ReachEnv::stateSizeFor("extended", A_);
    fingerprint_ = wire::wireFingerprint(model_->fingerprint, "extended", S_, A_);
  }
  void TearDown() override {
    std::error_code ec;
    if (!HasFailure()) fs::remove_all(dir_, ec);
    else std::fprintf(stderr, "kept %s for inspection\n", dir_.c_str());
  }
  // Each test its own domain: a per-process base from the pid plus a per-test offset (0..4, one per
  // test: ctest runs two tests side by side, in processes whose bases can coincide). 40..214; the
  // launcher test uses 217..231.
  uint32_t domain(uint32_t offset) const { return 40 + static_cast<uint32_t>(::getpid() % 35) * 5 + offset; }
  std::string path(const std::string& name) const { return dir_ + "/" + name; }

  std::string dir_;
  RobotModelPtr model_;
  int S_ = 0, A_ = 0;
  uint64_t fingerprint_ = 0;
};

TEST_F(DdsIntegration, ReplayReceivesFromTwoActorsRejectsForeignAndSnapshots) {
  const uint32_t dom = domain(0);
  const std::string d = std::to_string(dom);
  Child replay("poise-replay",
               {"--domain", d, "--stats", path("replay.json"), "--snapshot", path("replay.snap"), "--snapshot-every-s", "2", "--set",
                "replay.capacity=50000", "--set", "rate.samples_per_insert=0"},  // no learner here: no ratio to keep
               path("replay.log"));
  auto rj = waitForJson(path("replay.json"), seconds(10), [](const nlohmann::json&) { return true; });
  ASSERT_FALSE(rj.is_null()) << replay.log();

  // The test joins the domain too: it watches heartbeats and publishes foreign messages.
  auto participant = dds::Participant::create(dom);
  ASSERT_TRUE(participant.ok()) << participant.status().message();
  auto heartbeats = dds::Reader::create<poise_wire_Heartbeat>(**participant);
  ASSERT_TRUE(heartbeats.ok()) << heartbeats.status().message();
  auto writer = dds::Writer::create<poise_wire_TransitionBatch>(**participant);
  ASSERT_TRUE(writer.ok()) << writer.status().message();

  Child actor1("poise-actor", {"--id", "1", "--domain", d, "--stats", path("actor1.json"), "--max-steps-per-s", "3000", "--seed", "11"},
               path("actor1.log"));
  Child actor2("poise-actor",
               {"--id", "2", "--envs", "3", "--domain", d, "--stats", path("actor2.json"), "--max-steps-per-s", "3000", "--seed", "12"},
               path("actor2.log"));

  // Foreign messages: a wrong fingerprint, and a right one with a short states array.
  ASSERT_TRUE((*writer)->waitForReaders(1, seconds(10)).ok());
  wire::TransitionRows rows(ReplayDims{S_, A_, 3});
  {
    std::vector<float> s(S_, 0.1f), a(A_, 0.0f), g(3, 0.0f);
    for (int i = 0; i < 4; ++i) rows.append(TransitionView{s.data(), a.data(), -1.0f, s.data(), false, g.data(), true, 99, 0, 1, 0});
  }
  poise_wire_TransitionBatch foreign;
  wire::transitionsToWire(rows, wire::StreamPosition{99, 1, 0, 0}, fingerprint_ ^ 0x1234, &foreign);
  ASSERT_TRUE((*writer)->write(&foreign).ok());
  poise_wire_TransitionBatch truncated;
  wire::transitionsToWire(rows, wire::StreamPosition{99, 1, 1, 0}, fingerprint_, &truncated);
  truncated.states._length = 10;
  ASSERT_TRUE((*writer)->write(&truncated).ok());
  EXPECT_FALSE(wire::validateTransitions(truncated, {fingerprint_, {S_, A_, 3}}).ok());
  EXPECT_EQ(wire::validateTransitions(truncated, {fingerprint_, {S_, A_, 3}}).message(),
            "TransitionBatch.states: expected 4*" + std::to_string(S_) + " floats, got 10");

  // Both actors' transitions arrive, the foreign batches are counted, a periodic snapshot is written.
  rj = waitForJson(path("replay.json"), seconds(15), [](const nlohmann::json& j) {
    return count(j, "per_actor", "1") > 0 && count(j, "per_actor", "2") > 0 && count(j, "rejected", "TransitionBatch.fingerprint") >= 1 &&
           count(j, "rejected", "TransitionBatch.states") >= 1 && j["snapshots_written"].get<uint64_t>() >= 1;
  });
  EXPECT_GT(count(rj, "per_actor", "1"), 0u) << rj.dump() << replay.log();
  EXPECT_GT(count(rj, "per_actor", "2"), 0u) << rj.dump();
  EXPECT_EQ(count(rj, "rejected", "TransitionBatch.fingerprint"), 1u) << rj.dump();
  EXPECT_EQ(count(rj, "rejected", "TransitionBatch.states"), 1u) << rj.dump();
  EXPECT_EQ(count(rj, "per_actor", "99"), 0u) << rj.dump();
  EXPECT_GE(rj["snapshots_written"].get<uint64_t>(), 1u) << rj.dump();
  EXPECT_TRUE(fs::exists(path("replay.snap")));

  // Heartbeats of the replay arrive on the stats topic.
  bool saw_replay_heartbeat = false;
  for (int i = 0; i < 20 && !saw_replay_heartbeat; ++i) {
    auto n = (*heartbeats)->takeEach<poise_wire_Heartbeat>(milliseconds(500), 16, [&](const poise_wire_Heartbeat& m) {
      auto h = wire::heartbeatFromWire(m);
      if (h.ok() && h->role == "replay" && h->fingerprint == fingerprint_ && !h->stats_json.empty()) saw_replay_heartbeat = true;
    });
    ASSERT_TRUE(n.ok()) << n.status().message();
  }
  EXPECT_TRUE(saw_replay_heartbeat);

  // Let the service run until several periodic snapshots were written while inserting (~10 s on a
  // quiet machine; the wait is on the count so a loaded machine, whose snapshots take longer, passes).
  rj = waitForJson(path("replay.json"), seconds(40), [](const nlohmann::json& j) { return j["snapshots_written"].get<uint64_t>() >= 3; });
  EXPECT_GE(rj["snapshots_written"].get<uint64_t>(), 3u) << rj.dump();

  // Stop the actors first: each flushes its last batch and waits for the acknowledgements.
  EXPECT_EQ(actor1.stop(), 0) << actor1.log();
  EXPECT_EQ(actor2.stop(), 0) << actor2.log();
  const auto a1 = readJson(path("actor1.json")), a2 = readJson(path("actor2.json"));
  ASSERT_FALSE(a1.is_null());
  ASSERT_FALSE(a2.is_null());
  EXPECT_GT(a1["steps"].get<uint64_t>(), 0u);
  EXPECT_EQ(a2["envs"].get<int>(), 3);
  auto delivered = [](const nlohmann::json& a) {
    return a["published_transitions"].get<uint64_t>() - a["unmatched_transitions"].get<uint64_t>();
  };
  // Every transition an actor published while the replay was listening arrived (a batch written
  // while discovery was completing counts as unmatched yet may arrive too); none beyond published.
  rj = waitForJson(path("replay.json"), seconds(5), [&](const nlohmann::json& j) {
    return count(j, "per_actor", "1") >= delivered(a1) && count(j, "per_actor", "2") >= delivered(a2);
  });
  EXPECT_EQ(replay.stop(), 0) << replay.log();
  rj = readJson(path("replay.json"));
  ASSERT_FALSE(rj.is_null());
  EXPECT_GE(count(rj, "per_actor", "1"), delivered(a1)) << rj.dump() << "\n" << a1.dump();
  EXPECT_GE(count(rj, "per_actor", "2"), delivered(a2)) << rj.dump() << "\n" << a2.dump();
  EXPECT_LE(count(rj, "per_actor", "1"), a1["published_transitions"].get<uint64_t>());
  EXPECT_LE(count(rj, "per_actor", "2"), a2["published_transitions"].get<uint64_t>());
  EXPECT_EQ(count(rj, "missing_batches", "1"), 0u);
  EXPECT_EQ(count(rj, "missing_batches", "2"), 0u);
  EXPECT_EQ(rj["inserted"].get<uint64_t>(), count(rj, "per_actor", "1") + count(rj, "per_actor", "2"));

  // The final snapshot loads into a buffer of the same shape and holds what the replay held.
  ReplayConfig rc;
  rc.capacity = 50000;
  ReplayBuffer restored({S_, A_, 3}, rc);
  const Status st = restored.load(path("replay.snap"));
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_EQ(restored.size(), rj["size"].get<size_t>());
  EXPECT_EQ(restored.inserted(), rj["inserted"].get<uint64_t>());
  SampleBatch batch;
  ASSERT_TRUE(restored.sample(16, &batch));
  for (float r : batch.reward) EXPECT_TRUE(std::isfinite(r));

  // A restart restores the snapshot.
  Child again("poise-replay", {"--domain", d, "--stats", path("replay2.json"), "--snapshot", path("replay.snap"), "--snapshot-every-s", "0",
                               "--set", "replay.capacity=50000"},
              path("replay2.log"));
  auto r2 = waitForJson(path("replay2.json"), seconds(10), [](const nlohmann::json&) { return true; });
  EXPECT_EQ(r2.is_null() ? 0 : r2["restored_rows"].get<size_t>(), rj["size"].get<size_t>()) << again.log();
  EXPECT_EQ(again.stop(), 0) << again.log();
}

// A policy that maps the state to an action (Linear -> tanh -> scale), with the given version.
Policy makePolicy(const RobotModel& model, int S, int A, uint64_t version) {
  PolicyMeta meta;
  meta.robot_fingerprint = model.fingerprint;
  meta.version = version;
  meta.state_size = S;
  meta.action_size = A;
  meta.action_bound = 0.05;
  meta.state_layout = "extended";
  meta.hand = "right";
  Rng rng(version);
  Eigen::MatrixXd w(A, S);
  for (int i = 0; i < A; ++i)
    for (int j = 0; j < S; ++j) w(i, j) = 0.1 * rng.normal();
  std::vector<Layer> layers{Layer::linear(w, Eigen::VectorXd::Zero(A)), Layer::tanh(), Layer::scaleBy(Eigen::VectorXd::Constant(A, 0.05))};
  auto p = Policy::fromLayers(meta, layers);
  POISE_DEMAND(p.ok());
  return std::move(p).value();
}

// Without a replay of its own fingerprint (none, or only another robot's) an actor holds its first
// batch and stops acting, saying what it waits for; its weights thread still swaps in newer weights.
TEST_F(DdsIntegration, ActorHoldsWithoutItsReplayAndSwapsInNewerWeights) {
  const uint32_t dom = domain(1);
  auto participant = dds::Participant::create(dom);
  ASSERT_TRUE(participant.ok()) << participant.status().message();
  auto weights = dds::Writer::create<poise_wire_PolicyWeights>(**participant);
  ASSERT_TRUE(weights.ok()) << weights.status().message();
  auto publish = [&](const Policy& p, uint64_t fingerprint) {
    const std::vector<uint8_t> bytes = encodePolicy(p);
    poise_wire_PolicyWeights msg;
    wire::weightsToWire(bytes, p.meta(), p.meta().version, &msg);
    msg.fingerprint = fingerprint;
    const Status st = (*weights)->write(&msg);
    EXPECT_TRUE(st.ok()) << st.message();
  };
  // Published before the actor exists: transient-local hands it to the late joiner.
  publish(makePolicy(*model_, S_, A_, 7), fingerprint_);
  // Another robot's replay on the domain: it refuses this actor, so the actor must not flood it.
  FlowPublisher foreign_replay(**participant, fingerprint_ ^ 0xabc);

  Child actor("poise-actor", {"--id", "5", "--domain", std::to_string(dom), "--stats", path("actor.json"), "--max-steps-per-s", "2000"},
              path("actor.log"));
  auto aj = waitForJson(path("actor.json"), seconds(10), [](const nlohmann::json& j) { return j["policy_version"].get<uint64_t>() == 7; });
  ASSERT_FALSE(aj.is_null()) << actor.log();
  EXPECT_EQ(aj["policy_version"].get<uint64_t>(), 7u) << aj.dump() << actor.log();
  EXPECT_EQ(aj["weights_received"].get<uint64_t>(), 1u);

  // Foreign weights are rejected and counted; newer good ones are swapped in without a restart.
  publish(makePolicy(*model_, S_, A_, 8), fingerprint_ ^ 0xff);
  aj = waitForJson(path("actor.json"), seconds(5),
                   [](const nlohmann::json& j) { return count(j, "weights_rejected", "PolicyWeights.fingerprint") == 1; });
  EXPECT_EQ(count(aj, "weights_rejected", "PolicyWeights.fingerprint"), 1u) << aj.dump();
  publish(makePolicy(*model_, S_, A_, 9), fingerprint_);
  aj = waitForJson(path("actor.json"), seconds(5), [](const nlohmann::json& j) { return j["policy_version"].get<uint64_t>() == 9; });
  EXPECT_EQ(aj["policy_version"].get<uint64_t>(), 9u) << aj.dump();
  EXPECT_EQ(aj["weights_received"].get<uint64_t>(), 2u);

  // No replay of its own: one batch acted (64 steps, one env), nothing published, holding for the
  // replay, the foreign one heard and named in the stats.
  aj = waitForJson(path("actor.json"), seconds(5), [](const nlohmann::json& j) { return !j["foreign_replays"].empty(); });
  EXPECT_EQ(aj["steps"].get<uint64_t>(), 64u) << aj.dump();
  EXPECT_EQ(aj["published_batches"].get<uint64_t>(), 0u) << aj.dump();
  EXPECT_TRUE(aj["holding"].get<bool>()) << aj.dump();
  EXPECT_EQ(aj["waiting_for"].get<std::string>(), "replay") << aj.dump();
  char foreign[24];
  std::snprintf(foreign, sizeof foreign, "0x%016llx", static_cast<unsigned long long>(fingerprint_ ^ 0xabc));
  EXPECT_TRUE(aj["foreign_replays"].contains(foreign)) << aj.dump();
  EXPECT_EQ(actor.stop(), 0) << actor.log();
  // At stop it sends its held batch anyway; nobody of its fingerprint took it, and that is counted.
  aj = readJson(path("actor.json"));
  ASSERT_FALSE(aj.is_null());
  EXPECT_EQ(aj["steps"].get<uint64_t>(), 64u);
  EXPECT_LE(aj["published_batches"].get<uint64_t>(), 1u);
}

// Actor identity: two actors without --id get distinct automatic ids (top bit set, so never a
// hand-given one); a third given the id an earlier one runs under refuses to start (exit 2), naming
// both origins, and publishes nothing; the earlier one keeps running and logs the claimant. On
// domain 216, which no other test uses (no replay needed: nothing here is about transitions).
TEST_F(DdsIntegration, ActorIdsAreUniqueAndADuplicateIsRefused) {
  const std::string d = "216";
  const std::vector<std::string> common = {"--domain", d, "--max-steps-per-s", "200"};
  auto args = [&](std::vector<std::string> extra) {
    extra.insert(extra.end(), common.begin(), common.end());
    return extra;
  };
  Child first("poise-actor", args({"--stats", path("first.json")}), path("first.log"));
  Child second("poise-actor", args({"--stats", path("second.json")}), path("second.log"));
  auto running = [](const nlohmann::json& j) { return j["steps"].get<uint64_t>() > 0; };
  const auto fj = waitForJson(path("first.json"), seconds(15), running);
  const auto sj = waitForJson(path("second.json"), seconds(15), running);
  ASSERT_FALSE(fj.is_null() || sj.is_null()) << first.log() << second.log();
  const uint32_t first_id = fj["id"].get<uint32_t>(), second_id = sj["id"].get<uint32_t>();
  EXPECT_NE(first_id, second_id);
  EXPECT_GE(first_id, 0x80000000u);
  EXPECT_GE(second_id, 0x80000000u);
  EXPECT_NE(fj["origin"].get<std::string>(), sj["origin"].get<std::string>());

  // A hand-given duplicate of a running actor's id (given as the --set key: ids above 2^31 do not
  // fit the --id flag's int).
  Child duplicate("poise-actor", args({"--set", "actor.id=" + std::to_string(first_id), "--stats", path("dup.json")}), path("dup.log"));
  ASSERT_TRUE(duplicate.waitExit(seconds(20))) << duplicate.log();
  EXPECT_TRUE(duplicate.exitedWith(2)) << duplicate.log();
  const std::string why = duplicate.log();
  EXPECT_NE(why.find("actor.id " + std::to_string(first_id) + ": already used by the actor " + fj["origin"].get<std::string>()),
            std::string::npos)
      << why;
  const auto dj = readJson(path("dup.json"));
  if (!dj.is_null()) EXPECT_EQ(dj["published_batches"].get<uint64_t>(), 0u) << dj.dump();
  const auto deadline = Clock::now() + seconds(5);
  while (first.log().find("also claims id") == std::string::npos && Clock::now() < deadline) std::this_thread::sleep_for(milliseconds(100));
  EXPECT_NE(first.log().find("also claims id " + std::to_string(first_id)), std::string::npos) << first.log();
  EXPECT_EQ(first.stop(), 0) << first.log();
  EXPECT_EQ(second.stop(), 0) << second.log();
}

// actor.shield: the actor acts through the safety shield and, where it changed an action, also
// publishes the unchanged action's previewed outcome as a one-step episode of its own (top bit of
// the episode key set), unsafe, so the critic learns the proposal was bad. Read straight off DDS.
TEST_F(DdsIntegration, ShieldedActorPublishesCounterfactualRows) {
  const uint32_t dom = domain(3);
  auto participant = dds::Participant::create(dom);
  ASSERT_TRUE(participant.ok()) << participant.status().message();
  auto reader = dds::Reader::create<poise_wire_TransitionBatch>(**participant);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  FlowPublisher flow(**participant, fingerprint_);
  Child actor("poise-actor", {"--id", "3", "--domain", std::to_string(dom), "--stats", path("actor.json"), "--max-steps-per-s", "4000",
                              "--set", "actor.shield=true"},
              path("actor.log"));
  const wire::TransitionShape shape{fingerprint_, ReplayDims{S_, A_, 3}};
  uint64_t rows = 0, counterfactual = 0, counterfactual_unsafe = 0, counterfactual_one_step = 0, real_unsafe = 0;
  const auto until = std::chrono::steady_clock::now() + seconds(20);
  while ((counterfactual < 20 || rows < 2000) && std::chrono::steady_clock::now() < until) {
    auto taken = (*reader)->takeEach<poise_wire_TransitionBatch>(milliseconds(200), 16, [&](const poise_wire_TransitionBatch& msg) {
      auto views = wire::transitionsFromWire(msg, shape);
      ASSERT_TRUE(views.ok()) << views.status().message();
      for (const TransitionView& v : *views) {
        ++rows;
        if (v.episode >> 63) {
          ++counterfactual;
          counterfactual_unsafe += !v.safe;
          counterfactual_one_step += v.step == 1;
        } else {
          real_unsafe += !v.safe;
        }
      }
    });
    ASSERT_TRUE(taken.ok()) << taken.status().message();
  }
  EXPECT_EQ(actor.stop(), 0) << actor.log();
  // Warm-up acts at random, full scale: many proposals would tip the ZMP over.
  EXPECT_GE(counterfactual, 20u) << rows << " rows; " << actor.log();
  EXPECT_EQ(counterfactual_unsafe, counterfactual);
  EXPECT_EQ(counterfactual_one_step, counterfactual);
  // The shield takes out most unsafe steps: far fewer executed steps are unsafe than proposals.
  EXPECT_LT(real_unsafe, counterfactual) << rows << " rows";
  const nlohmann::json aj = readJson(path("actor.json"));
  ASSERT_FALSE(aj.is_null());
  EXPECT_TRUE(aj["shield"].get<bool>());
  EXPECT_GE(aj["counterfactual_transitions"].get<uint64_t>(), counterfactual);
}

// The whole loop: actors -> replay -> learner (sample requests) -> weights -> actors, with
// prioritized replay (TD errors back to the replay) and the rate limiter on. Tiny networks and a
// low warm-up so it runs on a loaded machine.
TEST_F(DdsIntegration, LearnerTrainsFromReplayAndActorsPickUpItsWeights) {
  const uint32_t dom = domain(2);
  const std::string d = std::to_string(dom);
  // The replay keeps the learner's ratio: 32 sampled rows per inserted row after 256 rows.
  Child replay("poise-replay",
               {"--domain", d, "--stats", path("replay.json"), "--set", "replay.capacity=50000", "--set", "learner.batch_size=32",
                "--set", "train.warmup_steps=256", "--set", "replay.sampler=prioritized"},
               path("replay.log"));
  Child learner("poise-learner",
                {"--domain", d, "--out", path("learner"), "--stats", path("learner.json"), "--publish-every", "20", "--checkpoint-every",
                 "200", "--set", "learner.hidden=32,32", "--set", "learner.batch_size=32", "--set", "train.warmup_steps=256",
                 "--set", "train.threads=1", "--set", "train.eval_every=1000", "--set", "train.eval_trials=5",
                 "--set", "replay.sampler=prioritized"},
                path("learner.log"));
  Child actor1("poise-actor", {"--id", "1", "--domain", d, "--stats", path("actor1.json"), "--max-steps-per-s", "2000", "--seed", "11"},
               path("actor1.log"));
  Child actor2("poise-actor", {"--id", "2", "--domain", d, "--stats", path("actor2.json"), "--max-steps-per-s", "2000", "--seed", "12"},
               path("actor2.log"));
  auto version = [](const nlohmann::json& j) {
    return j.is_null() || !j.contains("policy_version") ? uint64_t{0} : j["policy_version"].get<uint64_t>();
  };
  auto a1 = waitForJson(path("actor1.json"), seconds(25), [&](const nlohmann::json& j) { return version(j) > 0; });
  auto a2 = waitForJson(path("actor2.json"), seconds(10), [&](const nlohmann::json& j) { return version(j) > 0; });
  auto lj = waitForJson(path("learner.json"), seconds(20), [](const nlohmann::json& j) {
    return j["updates"].get<uint64_t>() > 0 && !j["checkpoint_path"].get<std::string>().empty() && j.contains("eval");
  });
  EXPECT_GT(version(a1), 0u) << a1.dump() << "\n" << learner.log() << actor1.log();
  EXPECT_GT(version(a2), 0u) << a2.dump() << "\n" << learner.log() << actor2.log();
  const auto running_rj = readJson(path("replay.json"));
  ASSERT_FALSE(running_rj.is_null());

  EXPECT_EQ(learner.stop(), 0) << learner.log();
  EXPECT_EQ(actor1.stop(), 0) << actor1.log();
  EXPECT_EQ(actor2.stop(), 0) << actor2.log();
  EXPECT_EQ(replay.stop(), 0) << replay.log();

  const auto rj = readJson(path("replay.json"));
  ASSERT_FALSE(rj.is_null()) << replay.log();
  EXPECT_GT(count(rj, "per_actor", "1"), 0u) << rj.dump();
  EXPECT_GT(count(rj, "per_actor", "2"), 0u) << rj.dump();
  EXPECT_GT(rj["sample_requests"].get<uint64_t>(), 0u) << rj.dump();
  EXPECT_GT(rj["samples_served"].get<uint64_t>(), 0u) << rj.dump();
  EXPECT_TRUE(rj["rejected"].empty()) << rj.dump();

  lj = readJson(path("learner.json"));
  ASSERT_FALSE(lj.is_null()) << learner.log();
  EXPECT_GT(lj["updates"].get<uint64_t>(), 0u) << lj.dump();
  EXPECT_GT(lj["weights_version"].get<uint64_t>(), 0u) << lj.dump();
  EXPECT_EQ(lj["error"].get<std::string>(), "") << lj.dump();
  EXPECT_TRUE(lj["rejected"].empty()) << lj.dump();
  const std::string ckpt = lj["checkpoint_path"].get<std::string>();
  EXPECT_EQ(ckpt, path("learner") + "/checkpoint.bin") << lj.dump();
  std::error_code ec;
  EXPECT_TRUE(fs::exists(ckpt, ec)) << ckpt;
  EXPECT_GT(fs::file_size(ckpt, ec), 0u) << ckpt;
  // The actors' transitions carry the learner's versions once they swapped its weights in.
  EXPECT_LE(version(readJson(path("actor1.json"))), lj["weights_version"].get<uint64_t>());

  // Periodic evaluation at the replay's env-step marks: rows in evals.csv, a policy per row, and a
  // final policy that loads.
  ASSERT_TRUE(lj.contains("eval")) << lj.dump();
  EXPECT_GE(lj["eval"]["env_steps"].get<uint64_t>(), 1000u) << lj.dump();
  std::ifstream evals(path("learner") + "/evals.csv");
  std::string line;
  int rows = 0;
  while (std::getline(evals, line)) ++rows;
  EXPECT_GE(rows, 2) << "header + at least one evaluation";
  EXPECT_TRUE(loadPolicy(path("learner") + "/policy.bin", model_->fingerprint).ok());
  EXPECT_GT(lj["policy_lag_median"].get<double>(), -1.0) << lj.dump();
  // Prioritized replay over the wire: the learner's TD errors reached the replay.
  EXPECT_GT(lj["priority_updates_sent"].get<uint64_t>(), 0u) << lj.dump();
  EXPECT_GT(rj["priority_updates"].get<uint64_t>(), 0u) << rj.dump();
  EXPECT_GT(rj["priority_rows"].get<uint64_t>(), 0u) << rj.dump();

  // The rate limiter held the ratio while the learner ran (the stats before the stop; at stop the
  // replay admits the actors' last batches): samples ~ (inserted - warm-up) * 32 within its
  // tolerance (2000 inserts' worth) plus one batch.
  const auto& rl = running_rj["rate_limiter"];
  EXPECT_EQ(rl["samples_per_insert"].get<double>(), 32.0) << running_rj.dump();
  const double inserted = rl["inserted"].get<double>(), sampled = rl["sampled"].get<double>();
  EXPECT_LE(std::abs((inserted - 256.0) * 32.0 - sampled), (2000.0 + 64) * 32.0) << running_rj.dump();
}

// Without a learner the rate limiter stops admitting transitions at min_size + tolerance: the
// replay's flow control holds the actor (it stops acting) instead of the replay filling with
// experience nobody samples; what is already on the way waits staged, and nothing is lost.
TEST_F(DdsIntegration, RateLimiterHoldsActorsBackWhenNoOneSamples) {
  const uint32_t dom = domain(4);
  const std::string d = std::to_string(dom);
  Child replay("poise-replay",
               {"--domain", d, "--stats", path("replay.json"), "--set", "replay.capacity=50000", "--set", "rate.samples_per_insert=1",
                "--set", "rate.min_size=1000", "--set", "rate.tolerance_inserts=500"},
               path("replay.log"));
  Child actor("poise-actor", {"--id", "1", "--domain", d, "--stats", path("actor.json"), "--seed", "3"}, path("actor.log"));
  auto aj = waitForJson(path("actor.json"), seconds(20), [](const nlohmann::json& j) { return j["flow_wait_s"].get<double>() > 2.0; });
  ASSERT_FALSE(aj.is_null()) << actor.log();
  EXPECT_GT(aj["flow_wait_s"].get<double>(), 2.0) << aj.dump() << actor.log();
  // Held, not acting: the actor's steps stay near the bound (what it published before it heard
  // admit = 0 waits staged in the replay). Batches published before the replay was discovered
  // reached no one and are not counted (a loaded machine starts the replay late: 6,144 such rows
  // were seen in one CI run).
  EXPECT_LT(aj["steps"].get<uint64_t>() - aj["unmatched_transitions"].get<uint64_t>(), 1500u + 64 * 64) << aj.dump();
  const auto held = readJson(path("replay.json"));
  ASSERT_FALSE(held.is_null());
  const uint64_t inserted = held["rate_limiter"]["inserted"].get<uint64_t>();
  EXPECT_GE(inserted, 1500u) << held.dump();
  EXPECT_LE(inserted, 1500u + 64) << held.dump();  // the batch that crossed the bound
  EXPECT_EQ(held["per_actor"]["1"].get<uint64_t>(), inserted + held["staged_rows"].get<uint64_t>()) << held.dump();
  EXPECT_EQ(actor.stop(), 0) << actor.log();
  EXPECT_EQ(replay.stop(), 0) << replay.log();
  const auto rj = readJson(path("replay.json"));
  ASSERT_FALSE(rj.is_null()) << replay.log();
  // Every published row was received (inserted or staged): flow control loses nothing.
  const auto af = readJson(path("actor.json"));
  EXPECT_GE(count(rj, "per_actor", "1"), af["published_transitions"].get<uint64_t>() - af["unmatched_transitions"].get<uint64_t>())
      << rj.dump() << af.dump();
  EXPECT_LE(count(rj, "per_actor", "1"), af["published_transitions"].get<uint64_t>()) << rj.dump() << af.dump();
  EXPECT_GT(rj["flow_messages"].get<uint64_t>(), 0u) << rj.dump();
}

TEST(WireConvert, PrioritiesAndFlowControlRoundTripAndFieldNamedErrors) {
  const std::vector<uint64_t> keys{3, 9, 27};
  std::vector<float> errors{0.5f, 1.5f, 0.25f};
  poise_wire_PriorityUpdate msg;
  wire::prioritiesToWire(keys, errors, 4, 0xabc, &msg);
  std::vector<uint64_t> k;
  std::vector<float> e;
  ASSERT_TRUE(wire::prioritiesFromWire(msg, 0xabc, &k, &e).ok());
  EXPECT_EQ(k, keys);
  EXPECT_EQ(e, errors);
  EXPECT_EQ(wire::rejectionReason(wire::prioritiesFromWire(msg, 0xabd, &k, &e)), "PriorityUpdate.fingerprint");
  errors[1] = std::nanf("");
  wire::prioritiesToWire(keys, errors, 4, 0xabc, &msg);
  EXPECT_EQ(wire::rejectionReason(wire::prioritiesFromWire(msg, 0xabc, &k, &e)), "PriorityUpdate.td_errors");
  const std::vector<float> short_errors{1.0f};
  wire::prioritiesToWire(keys, short_errors, 4, 0xabc, &msg);
  EXPECT_EQ(wire::rejectionReason(wire::prioritiesFromWire(msg, 0xabc, &k, &e)), "PriorityUpdate.td_errors");

  wire::FlowInfo f;
  f.admit = false;
  f.inserted = 77;
  poise_wire_FlowControl fm;
  wire::flowToWire(f, 0xabc, &fm);
  auto back = wire::flowFromWire(fm, 0xabc);
  ASSERT_TRUE(back.ok());
  EXPECT_FALSE(back->admit);
  EXPECT_EQ(back->inserted, 77u);
  EXPECT_EQ(wire::rejectionReason(wire::flowFromWire(fm, 0x1).status()), "FlowControl.fingerprint");
  fm.admit = 7;
  EXPECT_EQ(wire::rejectionReason(wire::flowFromWire(fm, 0xabc).status()), "FlowControl.admit");
}

TEST(WireConvert, SampleRequestAndReplyRoundTripAndFieldNamedErrors) {
  const ReplayDims dims{4, 2, 3};
  wire::SampleRequestInfo info;
  info.learner_id = 3;
  info.request_id = 42;
  info.batch_size = 2;
  info.min_size = 10;
  poise_wire_SampleRequest req;
  wire::sampleRequestToWire(info, 0xabc, &req);
  auto back = wire::sampleRequestFromWire(req, 0xabc);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back->request_id, 42u);
  EXPECT_EQ(back->min_size, 10u);
  EXPECT_EQ(wire::rejectionReason(wire::sampleRequestFromWire(req, 0xabd).status()), "SampleRequest.fingerprint");
  req.batch_size = wire::kMaxSampleRows + 1;
  EXPECT_EQ(wire::rejectionReason(wire::sampleRequestFromWire(req, 0xabc).status()), "SampleRequest.batch_size");
  req.batch_size = 0;  // a cancel
  ASSERT_TRUE(wire::sampleRequestFromWire(req, 0xabc).ok());
  EXPECT_TRUE(wire::sampleRequestFromWire(req, 0xabc)->cancel);

  SampleBatch b;
  b.size = 2;
  b.state.assign(8, 0.5f);
  b.action.assign(4, 0.01f);
  b.reward = {-1.0f, 0.0f};
  b.next_state.assign(8, 0.25f);
  b.terminal = {0.0f, 1.0f};
  b.weight = {1.0f, 1.0f};
  b.hindsight_goal.assign(6, 0.0f);
  b.key = {7, 8};
  b.policy_version = {0, 5};
  b.relabeled = {0, 0};
  b.safe = {1, 1};
  const std::string no_message;
  poise_wire_SampleReply rep;
  wire::sampleReplyToWire(b, dims, 3, 42, 0xabc, Status::Ok(), no_message, &rep);
  auto got = wire::sampleReplyFromWire(rep, 0xabc, dims);
  ASSERT_TRUE(got.ok()) << got.status().message();
  EXPECT_TRUE(got->served.ok());
  EXPECT_EQ(got->batch.size, 2);
  EXPECT_EQ(got->batch.policy_version, b.policy_version);
  EXPECT_EQ(got->batch.next_state, b.next_state);
  rep.rewards._length = 1;
  auto bad = wire::sampleReplyFromWire(rep, 0xabc, dims);
  EXPECT_EQ(wire::rejectionReason(bad.status()), "SampleReply.rewards") << bad.status().message();

  const Status empty(StatusCode::kUnavailable, "replay holds 3 transitions");
  const std::string msg = empty.message();
  wire::sampleReplyToWire(b, dims, 3, 43, 0xabc, empty, msg, &rep);
  EXPECT_EQ(rep.count, 0u);
  auto e = wire::sampleReplyFromWire(rep, 0xabc, dims);
  ASSERT_TRUE(e.ok()) << e.status().message();
  EXPECT_EQ(e->served.code(), StatusCode::kUnavailable);
  EXPECT_EQ(e->batch.size, 0);
}

TEST(WireConvert, RowsRoundTripAndFieldNamedErrors) {
  const ReplayDims dims{5, 2, 3};
  const uint64_t fp = wire::wireFingerprint(42, "paper", 5, 2);
  EXPECT_NE(fp, wire::wireFingerprint(42, "extended", 5, 2));
  EXPECT_NE(fp, wire::wireFingerprint(43, "paper", 5, 2));
  wire::TransitionRows rows(dims);
  std::vector<float> s{1, 2, 3, 4, 5}, s2{6, 7, 8, 9, 10}, a{0.1f, -0.1f}, g{0.5f, 0.6f, 0.7f};
  rows.append(TransitionView{s.data(), a.data(), -2.5f, s2.data(), true, g.data(), false, 3, 17, 4, 12});
  rows.append(TransitionView{s2.data(), a.data(), 1.0f, s.data(), false, g.data(), true, 3, 17, 5, 12});
  poise_wire_TransitionBatch msg;
  wire::transitionsToWire(rows, wire::StreamPosition{3, 0xabcdefull, 8, 6}, fp, &msg);
  EXPECT_EQ(msg.incarnation, 0xabcdefull);
  EXPECT_EQ(msg.sequence_number, 8u);
  EXPECT_EQ(msg.first_retained, 6u);
  auto views = wire::transitionsFromWire(msg, {fp, dims});
  ASSERT_TRUE(views.ok()) << views.status().message();
  ASSERT_EQ(views->size(), 2u);
  const TransitionView& v = (*views)[0];
  EXPECT_EQ(v.state[4], 5.0f);
  EXPECT_EQ(v.next_state[0], 6.0f);
  EXPECT_EQ(v.reward, -2.5f);
  EXPECT_TRUE(v.terminal);
  EXPECT_FALSE(v.safe);
  EXPECT_EQ(v.achieved_goal[2], 0.7f);
  EXPECT_EQ(v.actor_id, 3u);
  EXPECT_EQ(v.episode, 17u);
  EXPECT_EQ(v.step, 4u);
  EXPECT_EQ(v.policy_version, 12u);
  EXPECT_EQ((*views)[1].step, 5u);

  auto reason = [&](poise_wire_TransitionBatch m, const wire::TransitionShape& shape) {
    return wire::rejectionReason(wire::validateTransitions(m, shape));
  };
  EXPECT_EQ(reason(msg, {fp + 1, dims}), "TransitionBatch.fingerprint");
  EXPECT_EQ(reason(msg, {fp, {6, 2, 3}}), "TransitionBatch.state_dim");
  poise_wire_TransitionBatch bad = msg;
  bad.format_version = 99;
  EXPECT_EQ(reason(bad, {fp, dims}), "TransitionBatch.format_version");
  bad = msg;
  bad.steps._length = 1;
  EXPECT_EQ(reason(bad, {fp, dims}), "TransitionBatch.steps");
  std::vector<float> nan_reward{1.0f, std::nanf("")};
  bad = msg;
  bad.rewards._buffer = nan_reward.data();
  EXPECT_EQ(reason(bad, {fp, dims}), "TransitionBatch.rewards");
  bad = msg;
  bad.count = 0;
  EXPECT_EQ(reason(bad, {fp, dims}), "TransitionBatch.count");
  bad = msg;
  bad.first_retained = 9;  // after its own sequence number
  EXPECT_EQ(reason(bad, {fp, dims}), "TransitionBatch.first_retained");
}

TEST(WireConvert, FlowControlCarriesStreamAcknowledgements) {
  wire::FlowInfo info;
  info.sequence_number = 4;
  info.admit = false;
  info.inserted = 1000;
  info.replay_instance = 77;
  info.addStream(1, 11, 9, 5, 2);
  info.addStream(2, 22, 3, 3, 0);
  poise_wire_FlowControl msg;
  wire::flowToWire(info, 0x55, &msg);
  auto back = wire::flowFromWire(msg, 0x55);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_FALSE(back->admit);
  EXPECT_EQ(back->replay_instance, 77u);
  ASSERT_EQ(back->findStream(1, 11), 0);
  EXPECT_EQ(back->findStream(1, 22), -1);
  EXPECT_EQ(back->stream_expected[0], 9u);
  EXPECT_EQ(back->stream_durable[0], 5u);
  EXPECT_EQ(back->stream_nacks[0], 2u);
  EXPECT_EQ(back->findStream(2, 22), 1);
  EXPECT_EQ(wire::rejectionReason(wire::flowFromWire(msg, 0x56).status()), "FlowControl.fingerprint");
  poise_wire_FlowControl bad = msg;
  bad.stream_durable._length = 1;
  EXPECT_EQ(wire::rejectionReason(wire::flowFromWire(bad, 0x55).status()), "FlowControl.stream_durable");
  std::vector<uint64_t> ahead{10, 3};  // durable after expected for stream 0
  bad = msg;
  bad.stream_durable._buffer = ahead.data();
  EXPECT_EQ(wire::rejectionReason(wire::flowFromWire(bad, 0x55).status()), "FlowControl.stream_durable[0]");
}

}  // namespace
}  // namespace poise
