// SafetyShield properties: it never changes the environment it previews; a safe action passes
// unchanged; from rest (a statically stable start) every filtered step is safe, however violent the
// proposal; the filtered action is the proposal times the reported scale; the raw outcome kept
// for training is the unchanged action's real step.
#include "actor/safety_shield.h"
#include "tests/test_support.h"

namespace poise {
namespace {

EnvConfig config(uint64_t seed) {
  EnvConfig c;
  c.seed = seed;
  return c;
}

Eigen::VectorXd bangBang(Rng& rng, int n, double bound) {
  Eigen::VectorXd a(n);
  for (int k = 0; k < n; ++k) a[k] = rng.uniform(0.0, 1.0) < 0.5 ? -bound : bound;
  return a;
}

TEST(SafetyShield, PreviewLeavesTheEnvironmentUnchanged) {
  ReachEnv env(test::defaultRobot(), config(11));
  ASSERT_TRUE(env.reset().ok());
  Rng rng(3);
  SafetyShield shield;
  for (int k = 0; k < 20; ++k) {
    const Eigen::VectorXd q = env.q(), state = env.state();
    const int steps = env.steps();
    Eigen::VectorXd a = bangBang(rng, env.actionSize(), env.actionBound());
    shield.filter(env, a);
    EXPECT_EQ(env.q(), q);
    EXPECT_EQ(env.state(), state);
    EXPECT_EQ(env.steps(), steps);
    env.step(a);
  }
}

TEST(SafetyShield, FromRestEveryFilteredStepIsSafeAndSafeActionsPass) {
  ReachEnv env(test::defaultRobot(), config(12));
  Rng rng(5);
  SafetyShield shield;
  int raw_unsafe = 0, passed = 0;
  for (int e = 0; e < 200; ++e) {
    ASSERT_TRUE(env.reset().ok());
    const Eigen::VectorXd raw = bangBang(rng, env.actionSize(), env.actionBound());
    ReachEnv probe = env;
    const StepResult raw_step = probe.step(raw);
    const bool raw_safe = raw_step.stable && raw_step.collision_free;
    raw_unsafe += !raw_safe;
    Eigen::VectorXd a = raw;
    const ShieldResult sr = shield.filter(env, a);
    EXPECT_TRUE(sr.safe);
    EXPECT_TRUE(a.isApprox(sr.scale * raw) || (sr.scale == 0.0 && a.isZero()));
    if (raw_safe) {
      EXPECT_EQ(sr.scale, 1.0);
      EXPECT_EQ(a, raw);
      ++passed;
    }
    const StepResult r = env.step(a);
    EXPECT_TRUE(r.stable && r.collision_free) << "episode " << e << " scale " << sr.scale;
  }
  // Both branches were exercised: full-speed jumps from rest often tip the dynamic ZMP over.
  EXPECT_GT(raw_unsafe, 10);
  EXPECT_GT(passed, 10);
  EXPECT_EQ(shield.interventions(), raw_unsafe);
}

// The raw outcome training stores as a counterfactual: present exactly when the action was
// changed, and equal to what the environment does with the unchanged action.
TEST(SafetyShield, RawOutcomeIsTheUnchangedActionsRealStep) {
  ReachEnv env(test::defaultRobot(), config(13));
  Rng rng(8);
  SafetyShield shield;
  int changed = 0;
  for (int e = 0; e < 100; ++e) {
    ASSERT_TRUE(env.reset().ok());
    const Eigen::VectorXd raw = bangBang(rng, env.actionSize(), env.actionBound());
    Eigen::VectorXd a = raw;
    const ShieldResult sr = shield.filter(env, a);
    const ShieldRawOutcome* out = shield.rawOutcome();
    ASSERT_EQ(out != nullptr, sr.scale != 1.0);
    if (!out) continue;
    ++changed;
    ReachEnv probe = env;
    const StepResult r = probe.step(raw);
    EXPECT_FALSE(out->result.stable && out->result.collision_free);
    EXPECT_EQ(out->result.reward, r.reward);
    EXPECT_EQ(out->next_state, probe.state());
    EXPECT_EQ(out->p_W_hand, probe.handPosition());
  }
  EXPECT_GT(changed, 5);
}

}  // namespace
}  // namespace poise
