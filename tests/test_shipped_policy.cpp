// The shipped policy: loads against the default robot, and `poise eval` reproduces its committed
// report (same seed, same trials: the evaluation is deterministic, so within rounding).
#include <nlohmann/json.hpp>

#include <fstream>

#include "actor/evaluation.h"
#include "tests/test_support.h"

namespace poise {
namespace {

TEST(ShippedPolicy, ReproducesItsCommittedReport) {
  const std::string dir = POISE_MODELS_DIR;
  std::ifstream in(dir + "/poise_fast_policy.eval.json");
  ASSERT_TRUE(in) << "missing " << dir << "/poise_fast_policy.eval.json";
  const nlohmann::json report = nlohmann::json::parse(in);
  auto model = test::defaultRobot();
  ASSERT_TRUE(model);
  auto policy = loadPolicy(dir + "/poise_fast_policy.bin", model->fingerprint);
  ASSERT_TRUE(policy.ok()) << policy.status().message();
  EvalOptions opt;
  opt.trials = report["trials"].get<int>();
  opt.seed = report["seed"].get<uint64_t>();
  auto rep = evaluatePolicy(*policy, model, EnvConfig{}, opt);
  ASSERT_TRUE(rep.ok()) << rep.status().message();
  EXPECT_NEAR(rep->success_rate[0], report["success_rate"]["0.01"].get<double>(), 0.02);
  EXPECT_NEAR(rep->success_rate[1], report["success_rate"]["0.02"].get<double>(), 0.02);
  EXPECT_NEAR(rep->success_rate[2], report["success_rate"]["0.05"].get<double>(), 0.02);
  EXPECT_NEAR(rep->mean_final_error, report["mean_final_error_m"].get<double>(), 0.005);
  EXPECT_NEAR(rep->stable_fraction, report["stable_fraction"].get<double>(), 0.005);
}

TEST(ShippedPolicy, CorruptCopyIsRejected) {
  const std::string dir = POISE_MODELS_DIR;
  std::ifstream in(dir + "/poise_fast_policy.bin", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  ASSERT_GT(bytes.size(), 1000u);
  bytes[bytes.size() / 3] ^= 0x01;
  const std::string path = ::testing::TempDir() + "/corrupt_policy.bin";
  std::ofstream(path, std::ios::binary) << bytes;
  auto p = loadPolicy(path);
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.status().message().find(path), std::string::npos);
}

}  // namespace
}  // namespace poise
