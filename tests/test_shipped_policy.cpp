// The shipped policies (the default, the IK service's warm start; the paper networks' one; and the
// residual one on the guarded layout, the most accurate):
// each loads against the default robot, and `poise eval` reproduces its committed reports, raw and
// through the safety shield (same seed, same trials: the evaluation is
// deterministic, so within rounding; the tolerance absorbs a trial or two flipping when a
// compiler or vector width changes the last bits of the dynamics).
#include <nlohmann/json.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>

#include "actor/evaluation.h"
#include "common/kinematics.h"
#include "common/support_polygon.h"
#include "tests/test_support.h"

namespace poise {
namespace {

// Evaluates a shipped policy as its committed report says (trials, seed, shield) and compares.
void expectReproduces(const std::string& report_name, EvalReport* out = nullptr,
                      const std::string& policy_name = "poise_fast_policy.bin") {
  const std::string dir = POISE_MODELS_DIR;
  std::ifstream in(dir + "/" + report_name);
  ASSERT_TRUE(in) << "missing " << dir << "/" << report_name;
  const nlohmann::json report = nlohmann::json::parse(in);
  auto model = test::defaultRobot();
  ASSERT_TRUE(model);
  auto policy = loadPolicy(dir + "/" + policy_name, model->fingerprint);
  ASSERT_TRUE(policy.ok()) << policy.status().message();
  EvalOptions opt;
  opt.trials = report["trials"].get<int>();
  opt.seed = report["seed"].get<uint64_t>();
  opt.shield = report.value("shield", false);
  auto rep = evaluatePolicy(*policy, model, EnvConfig{}, opt);
  ASSERT_TRUE(rep.ok()) << rep.status().message();
  EXPECT_NEAR(rep->success_rate[0], report["success_rate"]["0.01"].get<double>(), 0.02);
  EXPECT_NEAR(rep->success_rate[1], report["success_rate"]["0.02"].get<double>(), 0.02);
  EXPECT_NEAR(rep->success_rate[2], report["success_rate"]["0.05"].get<double>(), 0.02);
  EXPECT_NEAR(rep->mean_final_error, report["mean_final_error_m"].get<double>(), 0.005);
  EXPECT_NEAR(rep->stable_fraction, report["stable_fraction"].get<double>(), 0.005);
  if (out) *out = *rep;
}

TEST(ShippedPolicy, ReproducesItsCommittedReport) { expectReproduces("poise_fast_policy.eval.json"); }

// Through the safety shield (actor/safety_shield.h): its own committed report, and fewer unsafe
// trials and more successes than the raw policy on the same trials.
TEST(ShippedPolicy, ShieldedReportReproducesAndBeatsTheRawPolicy) {
  EvalReport raw, shielded;
  expectReproduces("poise_fast_policy.eval.json", &raw);
  expectReproduces("poise_fast_policy.shielded.eval.json", &shielded);
  EXPECT_TRUE(shielded.shield);
  EXPECT_LT(shielded.unsafe_trial_fraction, raw.unsafe_trial_fraction);
  EXPECT_GT(shielded.success_rate[0], raw.success_rate[0]);
  EXPECT_GT(shielded.shield_intervention_fraction, 0.0);
}

// A shipped policy `<stem>.bin` with raw and shielded reports: both reproduce, the shield makes
// every trial safe and adds successes.
void expectBothReportsReproduce(const std::string& stem, EvalReport* raw, EvalReport* shielded) {
  expectReproduces(stem + ".eval.json", raw, stem + ".bin");
  expectReproduces(stem + ".shielded.eval.json", shielded, stem + ".bin");
  EXPECT_EQ(shielded->unsafe_trial_fraction, 0.0);
  EXPECT_GT(shielded->success_rate[0], raw->success_rate[0]);
}

// The residual policy (a bounded correction on the guarded yardstick, actor/dls_baseline.h): its
// reports reproduce, raw it meets the `fast` preset's target (95% at 1 cm), and through the
// shield it beats its own base, shielded, on the same trials.
TEST(ShippedPolicy, ResidualPolicyReproducesItsReportsMeetsTheTargetAndBeatsItsBaseShielded) {
  EvalReport raw, shielded;
  expectBothReportsReproduce("poise_fast_residual_policy", &raw, &shielded);
  EXPECT_GE(raw.success_rate[0], 0.95);
  auto policy = loadPolicy(std::string(POISE_MODELS_DIR) + "/poise_fast_residual_policy.bin");
  ASSERT_TRUE(policy.ok()) << policy.status().message();
  EXPECT_EQ(policy->meta().residual, "dls");
  EXPECT_EQ(policy->meta().state_layout, "guarded");
  EvalOptions opt;
  opt.trials = shielded.trials;
  opt.seed = 7;
  opt.shield = true;
  DlsBaselineConfig base;  // the policy's own base: the guarded yardstick with its limit gain
  base.balance = base.avoid = true;
  base.limit_gain = policy->meta().residual_limit_gain;
  base.speed = policy->meta().residual_speed;
  base.ramp_steps = static_cast<int>(policy->meta().residual_ramp_steps);
  base.ramp_on_sum = policy->meta().residual_ramp_on_sum;
  auto yardstick = evaluateBaseline(DlsBaseline(base), test::defaultRobot(), EnvConfig{}, opt);
  ASSERT_TRUE(yardstick.ok()) << yardstick.status().message();
  EXPECT_GT(shielded.success_rate[0], yardstick->success_rate[0]);
}

// The paper's networks (400-300 CReLU with batch norm) trained by `configs/paper_td3.yaml`: its
// reports reproduce, and through the shield it reaches the paper's 90% at 2 cm on the held-out
// trials, every trial safe (docs/research/22_paper_td3_shield.md, finding 18). Raw it does not, and the test says so,
// so a retrained file that quietly became safe raw would be noticed and documented.
TEST(ShippedPolicy, PaperNetworksPolicyReproducesItsReportsAndReachesThePaperFigureShielded) {
  EvalReport raw, shielded;
  expectBothReportsReproduce("poise_paper_td3_policy", &raw, &shielded);
  auto policy = loadPolicy(std::string(POISE_MODELS_DIR) + "/poise_paper_td3_policy.bin");
  ASSERT_TRUE(policy.ok()) << policy.status().message();
  EXPECT_EQ(policy->meta().preset, "paper_td3");
  EXPECT_EQ(policy->meta().residual, "");
  EXPECT_GE(shielded.success_rate[1], 0.90);
  EXPECT_LT(raw.success_rate[1], 0.90);
}

// Every shipped policy names its robot in its notes, so serving it on another robot says which
// robot it is for and what to do instead.
// One recorded episode (`poise eval --goal`, the report's tasks): it starts at the start, moves at
// most the action bound per joint and step, records the hand where FK puts it and the ZMP's signed
// distance to the polygon, and calls it reached only when it is.
TEST(ShippedPolicy, RecordedEpisodeIsTheEpisode) {
  auto model = test::defaultRobot();
  auto policy = loadPolicy(std::string(POISE_MODELS_DIR) + "/poise_paper_td3_policy.bin", model->fingerprint);
  ASSERT_TRUE(policy.ok()) << policy.status().message();
  const Eigen::VectorXd q_start = model->actuatedConfiguration(model->q_nominal);
  for (bool shield : {false, true}) {
    auto ep = rolloutPolicy(*policy, model, EnvConfig{}, q_start, Eigen::Vector3d(0.22, -0.10, 0.25), 0.01, shield);
    ASSERT_TRUE(ep.ok()) << ep.status().message();
    ASSERT_GE(ep->q.size(), 2u);
    EXPECT_TRUE(ep->q.front().isApprox(q_start));
    KinematicsData data(*model);
    forwardKinematics(*model, data, model->q_nominal);
    const SupportPolygon polygon = SupportPolygon::fromFeet(*model, data);
    bool all_safe = true;
    for (size_t s = 0; s < ep->q.size(); ++s) {
      if (s > 0) EXPECT_LE((ep->q[s] - ep->q[s - 1]).cwiseAbs().maxCoeff(), EnvConfig{}.action_bound + 1e-12);
      forwardKinematics(*model, data, model->fullConfiguration(ep->q[s]));
      EXPECT_LT((endEffectorPosition(*model, data, 0) - ep->hand_W[s]).norm(), 1e-12);
      EXPECT_NEAR(ep->margin[s], polygon.signedDistance(ep->zmp_W[s]), 1e-12);
      all_safe = all_safe && ep->safe[s];
    }
    EXPECT_DOUBLE_EQ(ep->final_error, (ep->hand_W.back() - Eigen::Vector3d(0.22, -0.10, 0.25)).norm());
    EXPECT_EQ(ep->reached, all_safe && ep->final_error < 0.01);
    EXPECT_EQ(all_safe, ep->first_unsafe_step < 0);
    if (shield) EXPECT_TRUE(all_safe) << "the shield lets no unsafe step through on this goal";
  }
  // A goal that is not a finite point is refused, not rolled out.
  EXPECT_FALSE(rolloutPolicy(*policy, model, EnvConfig{}, q_start, Eigen::Vector3d(0.2, NAN, 0.3), 0.01, false).ok());
}

TEST(ShippedPolicy, RefusedOnAnotherRobotNamingItsOwn) {
  auto poppy = test::poppyRobot();
  if (!poppy) FAIL() << "no Poppy URDF at " << test::poppyUrdfPath();
  for (const char* name : {"poise_fast_policy.bin", "poise_fast_residual_policy.bin", "poise_paper_td3_policy.bin"}) {
    const std::string path = std::string(POISE_MODELS_DIR) + "/" + name;
    auto policy = loadPolicy(path);
    ASSERT_TRUE(policy.ok()) << policy.status().message();
    EXPECT_EQ(policy->meta().notes.rfind("robot poise_humanoid; ", 0), 0u) << name << ": " << policy->meta().notes;
    const Status refused = loadPolicy(path, poppy->fingerprint).status();
    EXPECT_NE(refused.message().find("trained for robot 'poise_humanoid'"), std::string::npos) << refused.message();
    EXPECT_NE(refused.message().find("--policy none"), std::string::npos) << refused.message();
  }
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

namespace poise {
namespace {

int runPoise(const std::string& args, std::string* out) {
  FILE* p = popen((std::string(POISE_BIN_DIR) + "/poise " + args + " 2>&1").c_str(), "r");
  char buf[4096];
  while (size_t n = fread(buf, 1, sizeof buf, p)) out->append(buf, n);
  return WEXITSTATUS(pclose(p));
}

// A policy made when fingerprints hashed the files' text carries the robot's legacy fingerprint:
// it no longer loads, its error says why and what to do, and `poise policy migrate` re-stamps it
// (only for the very files it was made for) and names the robot in its notes, after which it loads
// and acts as before.
TEST(ShippedPolicy, LegacyFingerprintIsMigratedOnlyForItsOwnRobot) {
  auto model = test::defaultRobot();
  auto shipped = loadPolicy(std::string(POISE_MODELS_DIR) + "/poise_fast_policy.bin", model->fingerprint);
  ASSERT_TRUE(shipped.ok()) << shipped.status().message();
  PolicyMeta meta = shipped->meta();
  meta.robot_fingerprint = model->legacy_fingerprint;
  meta.notes = "env_steps=125120";  // as policies were written before they named their robot
  auto legacy = Policy::fromLayers(meta, shipped->layers());
  ASSERT_TRUE(legacy.ok());
  const std::string path = ::testing::TempDir() + "/legacy_" + std::to_string(::getpid()) + ".bin";
  ASSERT_TRUE(savePolicy(*legacy, path).ok());
  const Status refused = loadPolicy(path, model->fingerprint).status();
  EXPECT_NE(refused.message().find("--policy none"), std::string::npos) << refused.message();
  EXPECT_NE(refused.message().find("poise policy migrate"), std::string::npos) << refused.message();

  std::string out;
  EXPECT_EQ(runPoise("policy migrate --policy " + path + " --robot " + test::poppyConfigPath(), &out), 2) << out;  // not its robot
  EXPECT_NE(out.find("migrating would lie"), std::string::npos) << out;
  out.clear();
  ASSERT_EQ(runPoise("policy migrate --policy " + path, &out), 0) << out;
  auto migrated = loadPolicy(path, model->fingerprint);
  ASSERT_TRUE(migrated.ok()) << migrated.status().message();
  EXPECT_EQ(migrated->meta().notes, "robot poise_humanoid; env_steps=125120");
  const Eigen::VectorXd state = Eigen::VectorXd::LinSpaced(shipped->stateSize(), -0.5, 0.5);
  EXPECT_EQ(migrated->act(state), shipped->act(state));
  std::remove(path.c_str());
}

}  // namespace
}  // namespace poise
