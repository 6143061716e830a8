// SafetyShield properties: it never changes the environment it previews; as a one-step filter a
// safe action passes unchanged and from rest every filtered step is safe, however violent the
// proposal; with braking, every accepted step leaves a safe way to stop, so whole episodes of
// violent proposals stay safe; the filtered action is the proposal times the reported scale; the
// raw outcome kept for training is the unchanged action's real step.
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

// Without the braking check (brake_steps 0) the shield is the plain one-step filter: a safe action
// passes unchanged, and from rest (a statically stable start) every filtered step is safe.
TEST(SafetyShield, OneStepFromRestEveryFilteredStepIsSafeAndSafeActionsPass) {
  ReachEnv env(test::defaultRobot(), config(12));
  Rng rng(5);
  SafetyShield shield({1.0, 0.5, 0.25}, 0);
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

// With the braking check (default: half the velocity, then two holds) every accepted step leaves a
// safe way to stop (replayed on a copy: the step, half its velocity, then holds: the robot can stay
// at rest there, since from the second hold on the ZMP is the static CoM), and when no candidate
// passes the shield follows that plan: whole episodes of violent proposals never make an unsafe step.
TEST(SafetyShield, AcceptedStepsLeaveASafeWayToStop) {
  ReachEnv env(test::defaultRobot(), config(14));
  Rng rng(9);
  SafetyShield shield;
  int accepted_moves = 0, unsafe_steps = 0, braking = 0;
  for (int e = 0; e < 20; ++e) {
    ASSERT_TRUE(env.reset().ok());
    for (int k = 0; k < 30; ++k) {
      Eigen::VectorXd a = bangBang(rng, env.actionSize(), env.actionBound());
      const Eigen::VectorXd raw = a;
      const ShieldResult sr = shield.filter(env, a);
      ASSERT_TRUE(sr.safe) << "episode " << e << " step " << k;  // from a state the shield led to, it can always stop
      braking += sr.braking;
      if (sr.scale > 0.0) {
        ++accepted_moves;
        ReachEnv probe = env;
        const StepResult r1 = probe.step(a), r2 = probe.step(0.5 * a);
        EXPECT_TRUE(r1.stable && r1.collision_free && r2.stable && r2.collision_free);
        for (int hold = 0; hold < 4; ++hold) {
          const StepResult rh = probe.step(Eigen::VectorXd::Zero(a.size()));
          EXPECT_TRUE(rh.stable && rh.collision_free) << "hold " << hold;
        }
        EXPECT_TRUE(a.isApprox(sr.scale * raw));
      }
      const StepResult r = env.step(a);
      unsafe_steps += !(r.stable && r.collision_free);
    }
  }
  EXPECT_EQ(unsafe_steps, 0);
  EXPECT_GT(accepted_moves, 50);
  EXPECT_GT(braking, 0);  // the stopping plan was needed (a hold alone is not always safe after motion)
}

// The raw outcome training stores as a counterfactual: present exactly when the action was
// changed, and equal to what the environment does with the unchanged action.
TEST(SafetyShield, RawOutcomeIsTheUnchangedActionsRealStep) {
  ReachEnv env(test::defaultRobot(), config(13));
  Rng rng(8);
  SafetyShield shield;
  int unsafe = 0;
  for (int e = 0; e < 100; ++e) {
    ASSERT_TRUE(env.reset().ok());
    const Eigen::VectorXd raw = bangBang(rng, env.actionSize(), env.actionBound());
    ReachEnv probe = env;
    const StepResult r = probe.step(raw);
    const bool raw_safe = r.stable && r.collision_free;
    Eigen::VectorXd a = raw;
    const ShieldResult sr = shield.filter(env, a);
    const ShieldRawOutcome* out = shield.rawOutcome();
    ASSERT_EQ(out != nullptr, !raw_safe);
    if (!out) continue;
    ++unsafe;
    EXPECT_NE(sr.scale, 1.0);
    EXPECT_FALSE(out->result.stable && out->result.collision_free);
    EXPECT_EQ(out->result.reward, r.reward);
    EXPECT_EQ(out->next_state, probe.state());
    EXPECT_EQ(out->p_W_hand, probe.handPosition());
  }
  EXPECT_GT(unsafe, 5);
}

}  // namespace
}  // namespace poise
