// ReplayBuffer: FIFO eviction, sampler frequencies and importance weights, stale keys, hindsight
// relabeling across interleaved episodes, snapshots (round trip, corruption, truncation, dims),
// concurrency and config validation.
#include "replay/replay_buffer.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

namespace poise {
namespace {

// Dims of the small test rows: state [actor, episode, step, goal x3], action [key-ish], goal 3.
constexpr ReplayDims kDims{6, 2, 3};

// Owns the memory a TransitionView points into; every field is derived from `id` so any sampled row
// can be checked against what was inserted.
struct Row {
  std::vector<float> state, action, next_state, achieved;
  TransitionView view;
  Row(uint32_t actor, uint64_t episode, uint32_t step, float id) {
    state = {float(actor), float(episode), float(step), -1.0f, -1.0f, -1.0f};
    next_state = state;
    next_state[2] += 1.0f;
    action = {id, -id};
    achieved = {float(actor), float(episode), float(step)};
    view.state = state.data();
    view.action = action.data();
    view.next_state = next_state.data();
    view.achieved_goal = achieved.data();
    view.reward = id * 10.0f;
    view.terminal = step % 3 == 0;
    view.safe = step % 2 == 0;
    view.actor_id = actor;
    view.episode = episode;
    view.step = step;
    view.policy_version = static_cast<uint64_t>(id) + 100;
  }
};

void insertId(ReplayBuffer& b, float id) {
  Row r(0, static_cast<uint64_t>(id), 0, id);
  b.insert(r.view);
}

ReplayConfig configWith(int capacity, const std::string& sampler = "uniform", uint64_t seed = 7) {
  ReplayConfig c;
  c.capacity = capacity;
  c.sampler = sampler;
  c.seed = seed;
  return c;
}

std::string tempPath(const std::string& name) { return ::testing::TempDir() + "/replay_" + name; }

// Counts of each key over `draws` sampled rows.
std::map<uint64_t, int> keyCounts(ReplayBuffer& b, int draws, int batch = 1000) {
  std::map<uint64_t, int> counts;
  SampleBatch s;
  for (int done = 0; done < draws; done += batch) {
    EXPECT_TRUE(b.sample(batch, &s));
    for (uint64_t k : s.key) ++counts[k];
  }
  return counts;
}

TEST(ReplayConfig, ValidationNamesTheField) {
  EXPECT_TRUE(ReplayConfig{}.validate().ok());
  auto message = [](auto edit) {
    ReplayConfig c;
    edit(c);
    const Status s = c.validate();
    EXPECT_FALSE(s.ok());
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
    return s.message();
  };
  EXPECT_NE(message([](ReplayConfig& c) { c.capacity = 0; }).find("replay.capacity"), std::string::npos);
  EXPECT_NE(message([](ReplayConfig& c) { c.sampler = "rank"; }).find("replay.sampler"), std::string::npos);
  EXPECT_NE(message([](ReplayConfig& c) { c.priority_exponent = -1; }).find("replay.priority_exponent"), std::string::npos);
  EXPECT_NE(message([](ReplayConfig& c) { c.priority_exponent = NAN; }).find("replay.priority_exponent"), std::string::npos);
  EXPECT_NE(message([](ReplayConfig& c) { c.importance_exponent = 1.5; }).find("replay.importance_exponent"), std::string::npos);
  EXPECT_NE(message([](ReplayConfig& c) { c.her_fraction = -0.1; }).find("replay.her_fraction"), std::string::npos);
  EXPECT_NE((ReplayDims{0, 1, 0}).validate().message().find("replay.dims.state"), std::string::npos);
  EXPECT_NE((ReplayDims{1, 0, 0}).validate().message().find("replay.dims.action"), std::string::npos);
  EXPECT_NE((ReplayDims{1, 1, -1}).validate().message().find("replay.dims.goal"), std::string::npos);
}

TEST(ReplayConfig, BindsUnderThePrefix) {
  ReplayConfig c;
  ConfigBinder b;
  c.bind(b);
  ASSERT_TRUE(b.setAssignment("replay.capacity=1000").ok());
  ASSERT_TRUE(b.setAssignment("replay.sampler=prioritized").ok());
  ASSERT_TRUE(b.setAssignment("replay.her_fraction=0.8").ok());
  ASSERT_TRUE(b.setAssignment("replay.seed=9").ok());
  EXPECT_EQ(c.capacity, 1000);
  EXPECT_EQ(c.sampler, "prioritized");
  EXPECT_EQ(c.her_fraction, 0.8);
  EXPECT_EQ(c.seed, 9u);
}

TEST(ReplayBuffer, CreateReturnsErrorsAsStatus) {
  auto bad_config = ReplayBuffer::create(kDims, configWith(0));
  ASSERT_FALSE(bad_config.ok());
  EXPECT_NE(bad_config.status().message().find("replay.capacity"), std::string::npos);
  ReplayConfig her = configWith(10);
  her.her_fraction = 0.5;
  auto no_relabeler = ReplayBuffer::create(kDims, her);
  ASSERT_FALSE(no_relabeler.ok());
  EXPECT_NE(no_relabeler.status().message().find("replay.her_fraction"), std::string::npos);
  auto no_goal = ReplayBuffer::create({6, 2, 0}, her, [](float*, float*, float*, float*, const float*, bool) {});
  EXPECT_FALSE(no_goal.ok());
  auto good = ReplayBuffer::create(kDims, configWith(10));
  ASSERT_TRUE(good.ok());
  EXPECT_EQ((*good)->capacity(), 10);
  EXPECT_EQ((*good)->size(), 0u);
}

TEST(ReplayBuffer, FifoEvictsTheOldest) {
  ReplayBuffer b(kDims, configWith(5));
  for (int i = 0; i < 8; ++i) insertId(b, float(i));
  EXPECT_EQ(b.size(), 5u);
  EXPECT_EQ(b.inserted(), 8u);
  std::set<uint64_t> keys;
  SampleBatch s;
  ASSERT_TRUE(b.sample(500, &s));
  ASSERT_EQ(s.size, 500);
  for (int r = 0; r < s.size; ++r) {
    keys.insert(s.key[r]);
    // The key is the insertion number, and every field of the row belongs to that insertion.
    const float id = float(s.key[r]);
    EXPECT_EQ(s.action[r * 2], id);
    EXPECT_EQ(s.action[r * 2 + 1], -id);
    EXPECT_EQ(s.state[r * 6 + 1], id);       // episode = id
    EXPECT_EQ(s.next_state[r * 6 + 2], 1.0f);  // step + 1
    EXPECT_EQ(s.reward[r], id * 10.0f);
    EXPECT_EQ(s.terminal[r], 1.0f);  // step 0
    EXPECT_EQ(s.weight[r], 1.0f);
    EXPECT_EQ(s.policy_version[r], s.key[r] + 100);
    EXPECT_EQ(s.relabeled[r], 0);
  }
  EXPECT_EQ(keys, (std::set<uint64_t>{3, 4, 5, 6, 7}));
  EXPECT_EQ(b.sampled(), 500u);
}

TEST(ReplayBuffer, SampleFailsBelowMinSize) {
  ReplayBuffer b(kDims, configWith(10));
  SampleBatch s;
  s.size = 3;
  s.state.assign(5, 1.0f);
  EXPECT_FALSE(b.sample(4, &s));  // empty, min_size 1
  EXPECT_EQ(s.size, 0);
  EXPECT_TRUE(s.state.empty());
  EXPECT_TRUE(s.key.empty());
  for (int i = 0; i < 3; ++i) insertId(b, float(i));
  EXPECT_FALSE(b.sample(4, &s, 4));
  EXPECT_EQ(s.size, 0);
  EXPECT_FALSE(b.sample(0, &s));
  EXPECT_TRUE(b.sample(4, &s, 3));
  EXPECT_EQ(s.size, 4);
  EXPECT_EQ(s.state.size(), 4u * 6);
  EXPECT_EQ(b.sampled(), 4u);
}

TEST(ReplayBuffer, UniformFrequenciesAreUniform) {
  ReplayBuffer b(kDims, configWith(20));
  for (int i = 0; i < 30; ++i) insertId(b, float(i));  // wrapped: the live slots are not in key order
  const int draws = 20000;
  const auto counts = keyCounts(b, draws);
  ASSERT_EQ(counts.size(), 20u);
  const double expected = draws / 20.0;
  double chi2 = 0.0;
  for (const auto& [key, n] : counts) {
    EXPECT_GE(key, 10u);
    chi2 += (n - expected) * (n - expected) / expected;
  }
  // 19 degrees of freedom: P(chi2 > 43.8) = 0.001.
  EXPECT_LT(chi2, 43.8);
}

TEST(ReplayBuffer, PrioritizedFrequenciesFollowPriorityAndWeightsFollowPer) {
  ReplayConfig c = configWith(8, "prioritized");
  c.priority_exponent = 1.0;
  c.importance_exponent = 0.4;
  ReplayBuffer b(kDims, c);
  for (int i = 0; i < 4; ++i) insertId(b, float(i));
  b.updatePriorities({0, 1, 2, 3}, {1.0f, -2.0f, 3.0f, 4.0f});  // |td| counts
  const int draws = 40000;
  std::map<uint64_t, int> counts;
  SampleBatch s;
  for (int done = 0; done < draws; done += 1000) {
    ASSERT_TRUE(b.sample(1000, &s));
    double max_w = 0.0;
    for (int r = 0; r < s.size; ++r) max_w = std::max(max_w, std::pow(4.0 * (s.key[r] + 1) / 10.0, -0.4));
    for (int r = 0; r < s.size; ++r) {
      ++counts[s.key[r]];
      const double p = (s.key[r] + 1) / 10.0;
      EXPECT_NEAR(s.weight[r], std::pow(4.0 * p, -0.4) / max_w, 1e-5);
    }
  }
  for (uint64_t k = 0; k < 4; ++k) EXPECT_NEAR(counts[k] / double(draws), (k + 1) / 10.0, 0.01) << "key " << k;
}

TEST(ReplayBuffer, NewTransitionsGetTheLargestPrioritySeen) {
  ReplayConfig c = configWith(8, "prioritized");
  c.priority_exponent = 1.0;
  ReplayBuffer b(kDims, c);
  for (int i = 0; i < 4; ++i) insertId(b, float(i));
  b.updatePriorities({0, 1, 2, 3}, {1.0f, 2.0f, 3.0f, 4.0f});
  insertId(b, 4.0f);  // priority 4: P = 4/14
  const auto counts = keyCounts(b, 40000);
  EXPECT_NEAR(counts.at(4) / 40000.0, 4.0 / 14.0, 0.01);
  EXPECT_NEAR(counts.at(0) / 40000.0, 1.0 / 14.0, 0.01);
}

TEST(ReplayBuffer, StaleKeysAreIgnored) {
  ReplayConfig c = configWith(4, "prioritized");
  c.priority_exponent = 1.0;
  ReplayBuffer b(kDims, c);
  for (int i = 0; i < 8; ++i) insertId(b, float(i));  // keys 0..3 evicted; 4..7 live at priority 1
  // Evicted keys and a never-issued key: their huge errors must neither land on the slots that now
  // hold 4..7 nor raise the max priority given to new transitions.
  b.updatePriorities({0, 1, 2, 3, 1000}, {100.0f, 100.0f, 100.0f, 100.0f, 100.0f});
  b.updatePriorities({5}, {NAN});  // non-finite errors are ignored too
  auto counts = keyCounts(b, 20000);
  for (uint64_t k = 4; k < 8; ++k) EXPECT_NEAR(counts[k] / 20000.0, 0.25, 0.015) << "key " << k;
  insertId(b, 8.0f);  // evicts 4; priority still 1
  counts = keyCounts(b, 20000);
  EXPECT_EQ(counts.count(4), 0u);
  for (uint64_t k = 5; k < 9; ++k) EXPECT_NEAR(counts[k] / 20000.0, 0.25, 0.015) << "key " << k;
  // A live key still updates.
  b.updatePriorities({8}, {3.0f});  // priorities 1, 1, 1, 3
  counts = keyCounts(b, 20000);
  EXPECT_NEAR(counts[8] / 20000.0, 0.5, 0.015);
}

TEST(ReplayBuffer, HindsightPicksFutureGoalsOfTheSameEpisode) {
  // The relabeler writes the new goal into state[3..5] and next_state[3..5]; reward = goal's step,
  // terminal = safe, so the test can see exactly what it was given.
  std::atomic<int> calls{0};
  GoalRelabeler relabel = [&](float* state, float* next_state, float* reward, float* terminal, const float* goal,
                              bool safe) {
    for (int i = 0; i < 3; ++i) state[3 + i] = next_state[3 + i] = goal[i];
    *reward = goal[2];
    *terminal = safe ? 1.0f : 0.0f;
    ++calls;
  };
  ReplayConfig c = configWith(42);
  c.her_fraction = 0.5;
  ReplayBuffer b(kDims, c, relabel);
  // Two actors, both numbering their episodes 0, 1, ...; steps interleaved in the ring. 60 inserts
  // into capacity 42, so steps 0..2 of every episode are gone.
  for (uint32_t step = 0; step < 10; ++step) {
    for (uint32_t actor = 0; actor < 2; ++actor) {
      for (uint64_t episode = 0; episode < 3; ++episode) {
        Row r(actor, episode, step, float(step));
        b.insert(r.view);
      }
    }
  }
  ASSERT_EQ(b.size(), 42u);
  SampleBatch s;
  int relabeled = 0, rows = 0;
  std::set<float> future_offsets;
  for (int iter = 0; iter < 20; ++iter) {
    ASSERT_TRUE(b.sample(256, &s));
    for (int r = 0; r < s.size; ++r, ++rows) {
      const float* st = &s.state[r * 6];
      const float* nx = &s.next_state[r * 6];
      if (!s.relabeled[r]) {
        EXPECT_EQ(st[3], -1.0f);  // original goal untouched
        continue;
      }
      ++relabeled;
      EXPECT_EQ(st[3], st[0]) << "goal from another actor";
      EXPECT_EQ(st[4], st[1]) << "goal from another episode";
      EXPECT_GE(st[5], st[2]) << "goal from the past";
      EXPECT_GE(st[2], 3.0f) << "own step must be live (steps < 3 were evicted)";
      EXPECT_EQ(nx[3], st[3]);
      EXPECT_EQ(nx[5], st[5]);
      EXPECT_EQ(s.reward[r], st[5]);
      EXPECT_EQ(s.terminal[r], (uint32_t(st[2]) % 2 == 0) ? 1.0f : 0.0f);  // the row's own safe flag
      for (int i = 0; i < 3; ++i) EXPECT_EQ(s.hindsight_goal[r * 3 + i], st[3 + i]);
      future_offsets.insert(st[5] - st[2]);
    }
  }
  EXPECT_EQ(calls.load(), relabeled);
  EXPECT_NEAR(relabeled / double(rows), 0.5, 0.05);
  // "future" includes the step itself and reaches the latest step of the episode.
  EXPECT_TRUE(future_offsets.count(0.0f));
  EXPECT_TRUE(future_offsets.count(6.0f));
}

TEST(ReplayBuffer, HindsightWithOutOfOrderSteps) {
  // Steps of an episode may arrive out of order (e.g. a resent message); "future" is by step.
  GoalRelabeler relabel = [](float* state, float*, float*, float*, const float* goal, bool) { state[5] = goal[2]; };
  ReplayConfig c = configWith(16);
  c.her_fraction = 1.0;
  ReplayBuffer b(kDims, c, relabel);
  for (uint32_t step : {0u, 3u, 1u, 2u, 5u, 4u}) {
    Row r(1, 9, step, float(step));
    b.insert(r.view);
  }
  SampleBatch s;
  ASSERT_TRUE(b.sample(2000, &s));
  std::map<int, std::set<int>> goals_of;
  for (int r = 0; r < s.size; ++r) goals_of[int(s.state[r * 6 + 2])].insert(int(s.state[r * 6 + 5]));
  for (const auto& [step, goals] : goals_of) {
    EXPECT_EQ(*goals.begin(), step);
    EXPECT_EQ(*goals.rbegin(), 5);
    EXPECT_EQ(goals.size(), size_t(6 - step));
  }
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void writeFile(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

TEST(ReplaySnapshot, RoundTripRestoresRowsPrioritiesAndCounters) {
  ReplayConfig c = configWith(6, "prioritized");
  c.priority_exponent = 1.0;
  ReplayBuffer a(kDims, c);
  for (int i = 0; i < 9; ++i) insertId(a, float(i));  // wrapped ring
  a.updatePriorities({3, 4, 5, 6, 7, 8}, {1.0f, 1.0f, 1.0f, 1.0f, 1.0f, 7.0f});
  SampleBatch s;
  ASSERT_TRUE(a.sample(10, &s));
  const std::string path = tempPath("roundtrip.bin");
  ASSERT_TRUE(a.save(path).ok());
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));

  ReplayBuffer b(kDims, c);
  insertId(b, 42.0f);  // replaced by the load
  const Status st = b.load(path);
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_EQ(b.size(), 6u);
  EXPECT_EQ(b.inserted(), 9u);
  EXPECT_EQ(b.sampled(), 10u);
  // Saving the restored buffer reproduces the file byte for byte.
  const std::string again = tempPath("roundtrip2.bin");
  ASSERT_TRUE(b.save(again).ok());
  EXPECT_EQ(readFile(path), readFile(again));
  // Same rows under the same keys, drawn with the same priorities (key 8: 7/12).
  const auto counts = keyCounts(b, 40000);
  EXPECT_EQ(counts.begin()->first, 3u);
  EXPECT_NEAR(counts.at(8) / 40000.0, 7.0 / 12.0, 0.01);
  ASSERT_TRUE(b.sample(200, &s));
  for (int r = 0; r < s.size; ++r) EXPECT_EQ(s.action[r * 2], float(s.key[r]));
  // Keys continue after the load; the max priority (7) carried over.
  insertId(b, 9.0f);  // evicts 3
  const auto after = keyCounts(b, 40000);
  EXPECT_EQ(after.count(3), 0u);
  EXPECT_NEAR(after.at(9) / 40000.0, 7.0 / 18.0, 0.01);
}

TEST(ReplaySnapshot, UniformRoundTripAndSmallerCapacityKeepsTheNewest) {
  ReplayBuffer a(kDims, configWith(10));
  for (int i = 0; i < 7; ++i) insertId(a, float(i));
  const std::string path = tempPath("uniform.bin");
  ASSERT_TRUE(a.save(path).ok());
  ReplayBuffer small(kDims, configWith(4));
  ASSERT_TRUE(small.load(path).ok());
  EXPECT_EQ(small.size(), 4u);
  EXPECT_EQ(small.inserted(), 7u);
  const auto counts = keyCounts(small, 2000);
  EXPECT_EQ(counts.size(), 4u);
  EXPECT_EQ(counts.begin()->first, 3u);
  insertId(small, 7.0f);
  EXPECT_EQ(keyCounts(small, 2000).begin()->first, 4u);
  // Empty buffers save and load too.
  ReplayBuffer empty(kDims, configWith(3));
  ASSERT_TRUE(empty.save(path).ok());
  ASSERT_TRUE(small.load(path).ok());
  EXPECT_EQ(small.size(), 0u);
}

class ReplaySnapshotErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    ReplayBuffer a(kDims, configWith(10, "prioritized"));
    for (int i = 0; i < 10; ++i) insertId(a, float(i));
    ASSERT_TRUE(a.save(path_).ok());
    bytes_ = readFile(path_);
    for (int i = 0; i < 3; ++i) insertId(target_, float(i));
  }
  void expectRejected(StatusCode code, const std::string& field) {
    const Status st = target_.load(path_);
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.code(), code) << st.message();
    EXPECT_NE(st.message().find(path_), std::string::npos) << st.message();
    EXPECT_NE(st.message().find(field), std::string::npos) << st.message();
    EXPECT_EQ(target_.size(), 3u);  // unchanged
    EXPECT_EQ(target_.inserted(), 3u);
  }
  // One file per test: ctest runs these cases as parallel processes.
  const std::string path_ =
      tempPath(std::string("errors_") + ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".bin");
  std::string bytes_;
  ReplayBuffer target_{kDims, configWith(10, "prioritized")};
};

TEST_F(ReplaySnapshotErrors, CorruptByteIsRejected) {
  for (size_t at : {bytes_.size() / 2, bytes_.size() - 20, size_t{70}}) {
    std::string bad = bytes_;
    bad[at] ^= 0x10;
    writeFile(path_, bad);
    expectRejected(StatusCode::kDataLoss, "checksum");
  }
}

TEST_F(ReplaySnapshotErrors, TruncatedFileIsRejected) {
  writeFile(path_, bytes_.substr(0, bytes_.size() - 5));
  expectRejected(StatusCode::kDataLoss, "truncated");
  writeFile(path_, bytes_.substr(0, 20));
  expectRejected(StatusCode::kDataLoss, "truncated");
  writeFile(path_, "");
  expectRejected(StatusCode::kDataLoss, "truncated");
}

TEST_F(ReplaySnapshotErrors, WrongDimsAreRejected) {
  ReplayBuffer wider({7, 2, 3}, configWith(10));
  const Status st = wider.load(path_);
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find(path_), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("dims.state"), std::string::npos) << st.message();
  ReplayBuffer goal_less({6, 2, 0}, configWith(10));
  EXPECT_NE(goal_less.load(path_).message().find("dims.goal"), std::string::npos);
}

TEST_F(ReplaySnapshotErrors, WrongVersionMagicAndMissingFileAreRejected) {
  std::string bad = bytes_;
  bad[8] = 9;  // version
  writeFile(path_, bad);
  expectRejected(StatusCode::kInvalidArgument, "version");
  bad = bytes_;
  bad[0] = 'X';
  writeFile(path_, bad);
  expectRejected(StatusCode::kDataLoss, "magic");
  std::filesystem::remove(path_);
  expectRejected(StatusCode::kNotFound, "cannot open");
}

// save() copies in chunks with the lock released in between: a snapshot taken while inserts
// overwrite the oldest rows is still one FIFO window (consecutive ids ending where save() began),
// never a mix with holes.
TEST(ReplaySnapshot, SavedWhileInsertingIsAConsecutiveWindow) {
  ReplayConfig c = configWith(40000, "uniform");
  ReplayBuffer b(kDims, c);
  for (int i = 0; i < 40000; ++i) insertId(b, float(i));
  std::atomic<bool> stop{false};
  std::thread producer([&] {
    for (int i = 40000; !stop.load() && i < 4000000; ++i) insertId(b, float(i));
  });
  const std::string path = tempPath("while_inserting.bin");
  std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const Status st = b.save(path);
  stop = true;
  producer.join();
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_GT(b.lastSaveMaxLockMs(), 0.0);

  ReplayBuffer r(kDims, c);
  ASSERT_TRUE(r.load(path).ok());
  ASSERT_GT(r.size(), 0u);
  const uint64_t newest = r.inserted() - 1, oldest = r.inserted() - r.size();
  SampleBatch s;
  ASSERT_TRUE(r.sample(20000, &s));
  for (int k = 0; k < s.size; ++k) {
    const float id = s.action[k * 2];
    ASSERT_EQ(id, float(s.key[k]));  // the row is the one its key names
    ASSERT_GE(s.key[k], oldest);
    ASSERT_LE(s.key[k], newest);
  }
}

TEST(ReplayBuffer, ConcurrentInsertSampleUpdateAndSave) {
  ReplayConfig c = configWith(2000, "prioritized");
  c.her_fraction = 0.3;
  GoalRelabeler relabel = [](float* state, float*, float*, float*, const float* goal, bool) { state[5] = goal[2]; };
  ReplayBuffer b(kDims, c, relabel);
  constexpr int kInserts = 20000, kSamples = 500;
  std::atomic<bool> done{false};
  std::thread producer([&] {
    for (int i = 0; i < kInserts; ++i) {
      Row r(uint32_t(i % 3), uint64_t(i / 60), uint32_t((i / 3) % 20), float(i));
      b.insert(r.view);
    }
    done = true;
  });
  std::thread learner([&] {
    SampleBatch s;
    std::vector<float> td;
    for (int iter = 0; iter < kSamples;) {
      if (!b.sample(64, &s, 100)) continue;  // spins until the producer has inserted 100
      td.assign(s.key.size(), 0.5f + (iter++ % 7));
      b.updatePriorities(s.key, td);
      for (int r = 0; r < s.size; ++r) ASSERT_EQ(s.action[r * 2], float(s.key[r]));  // rows never torn
    }
  });
  std::thread snapshotter([&] {
    for (int i = 0; i < 3 && !done; ++i) EXPECT_TRUE(b.save(tempPath("concurrent.bin")).ok());
  });
  producer.join();
  learner.join();
  snapshotter.join();
  EXPECT_EQ(b.inserted(), uint64_t(kInserts));
  EXPECT_EQ(b.size(), 2000u);
  EXPECT_EQ(b.sampled(), uint64_t(kSamples) * 64);
}

}  // namespace
}  // namespace poise
