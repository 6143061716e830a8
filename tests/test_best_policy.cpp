// BestPolicyRecord (actor/best_policy.h): which evaluated policy a run keeps as policy_best.bin,
// what a resumed run compares against, and what a damaged record says.
#include "actor/best_policy.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "common/atomic_file.h"

namespace poise {
namespace {

namespace fs = std::filesystem;

// A one-layer policy whose bias tells the versions apart.
Policy policyTagged(double tag) {
  PolicyMeta m;
  m.robot_fingerprint = 0x0123456789abcdefull;
  m.state_size = 2;
  m.action_size = 1;
  m.action_bound = 0.05;
  m.state_layout = "paper";
  m.hand = "right";
  auto p = Policy::fromLayers(m, {Layer::linear(Eigen::MatrixXd::Ones(1, 2), Eigen::VectorXd::Constant(1, tag))});
  EXPECT_TRUE(p.ok()) << p.status().message();
  return std::move(p).value();
}

EvalReport reportOf(double s1, double s2, double s5, double mean_error) {
  EvalReport r;
  r.trials = 100;
  r.tolerances = {0.01, 0.02, 0.05};
  r.success_rate = {s1, s2, s5};
  r.mean_final_error = mean_error;
  r.stable_fraction = 0.97;
  return r;
}

// The tag of the policy now in policy_best.bin.
double keptTag(const BestPolicyRecord& record) {
  auto p = loadPolicy(record.policyPath());
  EXPECT_TRUE(p.ok()) << p.status().message();
  return p.ok() ? p->act(Eigen::VectorXd::Zero(2))[0] : -1.0;
}

class BestPolicyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/best_policy_" + std::to_string(::getpid()) + "_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string dir_;
};

TEST_F(BestPolicyTest, KeepsTheHighestSuccessAtItsToleranceAndBreaksTiesOnTheError) {
  auto record = BestPolicyRecord::open(dir_, 0.02, /*resuming=*/false);
  ASSERT_TRUE(record.ok()) << record.status().message();
  EXPECT_TRUE(record->empty());
  auto offer = [&](double tag, const EvalReport& r, int64_t steps) {
    auto kept = record->offer(policyTagged(tag), r, steps, static_cast<uint64_t>(steps));
    EXPECT_TRUE(kept.ok()) << kept.status().message();
    return kept.ok() && *kept;
  };
  EXPECT_TRUE(offer(0.001, reportOf(0.00, 0.00, 0.10, 0.30), 25000));  // the first is always kept
  EXPECT_TRUE(offer(0.002, reportOf(0.40, 0.45, 0.50, 0.05), 50000));
  // Better at 1 cm and 5 cm but worse at the record's 2 cm: not kept.
  EXPECT_FALSE(offer(0.003, reportOf(0.44, 0.44, 0.90, 0.01), 75000));
  EXPECT_FALSE(offer(0.004, reportOf(0.40, 0.45, 0.50, 0.06), 100000));  // same rate, larger error
  EXPECT_TRUE(offer(0.005, reportOf(0.40, 0.45, 0.50, 0.04), 125000));   // same rate, smaller error
  EXPECT_FALSE(offer(0.006, reportOf(0.00, 0.00, 0.00, 0.31), 150000));  // the collapse after the peak
  EXPECT_EQ(record->envSteps(), 125000);
  EXPECT_DOUBLE_EQ(record->success(), 0.45);
  EXPECT_NEAR(keptTag(*record), 0.005, 1e-12);

  auto text = readWholeFile(record->recordPath());
  ASSERT_TRUE(text.ok());
  for (const char* field : {"\"env_steps\": 125000", "\"tolerance\": 0.02", "\"success\": 0.45", "\"success_0.05\": 0.5", "\"policy_fnv1a64\""})
    EXPECT_NE(text->find(field), std::string::npos) << field << " not in " << *text;
}

TEST_F(BestPolicyTest, AResumedRunComparesAgainstItsEarlierPeakAndAFreshRunDoesNot) {
  {
    auto record = BestPolicyRecord::open(dir_, 0.01, false);
    ASSERT_TRUE(record.ok());
    ASSERT_TRUE(record->offer(policyTagged(0.01), reportOf(0.60, 0.60, 0.60, 0.02), 150000, 150000).ok());
  }
  auto resumed = BestPolicyRecord::open(dir_, 0.01, /*resuming=*/true);
  ASSERT_TRUE(resumed.ok()) << resumed.status().message();
  EXPECT_EQ(resumed->envSteps(), 150000);
  auto kept = resumed->offer(policyTagged(0.02), reportOf(0.30, 0.30, 0.30, 0.05), 175000, 175000);
  ASSERT_TRUE(kept.ok());
  EXPECT_FALSE(*kept);
  EXPECT_NEAR(keptTag(*resumed), 0.01, 1e-12);

  auto fresh = BestPolicyRecord::open(dir_, 0.01, /*resuming=*/false);
  ASSERT_TRUE(fresh.ok());
  EXPECT_TRUE(fresh->empty());
  kept = fresh->offer(policyTagged(0.03), reportOf(0.30, 0.30, 0.30, 0.05), 25000, 25000);
  ASSERT_TRUE(kept.ok());
  EXPECT_TRUE(*kept);
  EXPECT_NEAR(keptTag(*fresh), 0.03, 1e-12);
}

TEST_F(BestPolicyTest, ADamagedRecordIsAnErrorNamingTheFileAndTheField) {
  const std::string json = dir_ + "/best.json";
  ASSERT_TRUE(writeFileAtomically(json, "{\"env_steps\": 5, \"tolerance\": 0.01, \"success\": 0.5}").ok());
  auto r = BestPolicyRecord::open(dir_, 0.01, true);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("best.json"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("mean_final_error"), std::string::npos) << r.status().message();

  ASSERT_TRUE(writeFileAtomically(json, "{ not json").ok());
  r = BestPolicyRecord::open(dir_, 0.01, true);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("best.json"), std::string::npos) << r.status().message();

  {
    auto record = BestPolicyRecord::open(dir_, 0.02, false);
    ASSERT_TRUE(record.ok());
    ASSERT_TRUE(record->offer(policyTagged(0.01), reportOf(0.5, 0.5, 0.5, 0.02), 10, 10).ok());
  }
  r = BestPolicyRecord::open(dir_, 0.05, true);  // resumed with another tolerance
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("'tolerance'"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("train.best_tolerance"), std::string::npos) << r.status().message();
}

TEST_F(BestPolicyTest, APolicyNewerThanItsRecordIsAWarningAndTheRecordStaysTheBar) {
  {
    auto record = BestPolicyRecord::open(dir_, 0.01, false);
    ASSERT_TRUE(record.ok());
    ASSERT_TRUE(record->offer(policyTagged(0.01), reportOf(0.5, 0.5, 0.5, 0.02), 10, 10).ok());
  }
  // A crash after the policy's write and before the record's.
  ASSERT_TRUE(savePolicy(policyTagged(0.02), dir_ + "/policy_best.bin").ok());
  auto resumed = BestPolicyRecord::open(dir_, 0.01, true);
  ASSERT_TRUE(resumed.ok()) << resumed.status().message();
  EXPECT_DOUBLE_EQ(resumed->success(), 0.5);
  auto kept = resumed->offer(policyTagged(0.03), reportOf(0.4, 0.4, 0.4, 0.02), 20, 20);
  ASSERT_TRUE(kept.ok());
  EXPECT_FALSE(*kept);
}

TEST_F(BestPolicyTest, AToleranceTheReportDoesNotHoldIsAnErrorNamingTheKey) {
  auto record = BestPolicyRecord::open(dir_, 0.03, false);
  ASSERT_TRUE(record.ok());
  auto kept = record->offer(policyTagged(0.01), reportOf(0.5, 0.5, 0.5, 0.02), 10, 10);
  ASSERT_FALSE(kept.ok());
  EXPECT_NE(kept.status().message().find("train.best_tolerance"), std::string::npos) << kept.status().message();
  EXPECT_FALSE(fs::exists(record->policyPath()));
}

}  // namespace
}  // namespace poise
