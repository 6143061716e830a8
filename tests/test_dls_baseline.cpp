// DlsBaseline properties: every step respects its ramped speed cap; without the cap the guided
// layout's least-squares step reaches almost every goal (so the state hands the policy a working
// IK direction); and the evaluation measures the baseline on the same trials and terms as a
// policy (success needs every step safe, so its success is at most its reach).
#include "actor/dls_baseline.h"
#include "actor/evaluation.h"
#include "actor/policy.h"
#include "tests/test_support.h"

namespace poise {
namespace {

EnvConfig guided(uint64_t seed) {
  EnvConfig c;
  c.seed = seed;
  c.state = "guided";
  return c;
}

// From rest the cap rises by speed * bound / ramp per step (never above speed * bound), read from
// the last step q - q_prev in the state; far from the goal the step runs at the cap.
TEST(DlsBaseline, StepsStayUnderTheRampedCap) {
  ReachEnv env(test::defaultRobot(), guided(8));
  ASSERT_TRUE(env.reset().ok());
  const DlsBaseline baseline({0.5, 10});
  Eigen::VectorXd a;
  double last = 0.0;
  const double top = 0.5 * env.actionBound();
  for (int t = 0; t < 40; ++t) {
    baseline.act(env, a);
    const double largest = a.cwiseAbs().maxCoeff();
    EXPECT_LE(largest, std::min(top, last + top / 10) + 1e-12) << "step " << t;
    if (t < 10) {
      EXPECT_LE(largest, top * (t + 1) / 10 + 1e-12) << "step " << t;  // the ramp from rest
    }
    const Eigen::VectorXd q_before = env.q();
    if (env.step(a).done) break;
    last = (env.q() - q_before).cwiseAbs().maxCoeff();
  }
}

// An untrained residual policy is the baseline: a network that outputs zero leaves the baseline's
// action, and a constant output adds to it, clipped to the bound.
TEST(DlsBaseline, ResidualPolicyAddsItsNetworkToTheBaseline) {
  for (const bool balance : {false, true}) {
  EnvConfig ec = guided(10);
  ec.state = balance ? "balanced" : "guided";
  ReachEnv env(test::defaultRobot(), ec);
  ASSERT_TRUE(env.reset().ok());
  const int n = env.actionSize(), S = env.stateSize();
  PolicyMeta meta;
  meta.state_size = S;
  meta.action_size = n;
  meta.action_bound = env.actionBound();
  meta.state_layout = ec.state;
  meta.residual = "dls";
  meta.residual_speed = 0.5;
  meta.residual_ramp_steps = 20;
  Eigen::VectorXd offset = Eigen::VectorXd::Zero(n);
  auto zero = Policy::fromLayers(meta, {Layer::linear(Eigen::MatrixXd::Zero(n, S), offset)});
  offset[0] = 0.04;
  offset[1] = -0.001;
  auto shifted = Policy::fromLayers(meta, {Layer::linear(Eigen::MatrixXd::Zero(n, S), offset)});
  ASSERT_TRUE(zero.ok() && shifted.ok()) << zero.status().message();
  DlsBaselineConfig bc;
  bc.balance = balance;
  const DlsBaseline baseline(bc);
  Eigen::VectorXd a_base;
  for (int t = 0; t < 30; ++t) {
    baseline.act(env, a_base);
    EXPECT_EQ(zero->act(env.state()), a_base) << "step " << t << " balance " << balance;
    const Eigen::VectorXd expected = (a_base + offset).cwiseMax(-env.actionBound()).cwiseMin(env.actionBound());
    EXPECT_EQ(shifted->act(env.state()), expected) << "step " << t << " balance " << balance;
    if (env.step(a_base).done) break;
  }
  }
}

// The balance step fixes the plain step's main failure (goals reached in a pose whose CoM is
// outside the support polygon): on the same trials it has fewer unsafe trials and more successes.
TEST(DlsBaseline, BalanceStepMakesFewerUnsafeTrials) {
  EvalOptions opt;
  opt.trials = 100;
  opt.seed = 20240;
  DlsBaselineConfig balanced;
  balanced.balance = true;
  auto plain = evaluateBaseline(DlsBaseline(), test::defaultRobot(), EnvConfig{}, opt);
  auto with_balance = evaluateBaseline(DlsBaseline(balanced), test::defaultRobot(), EnvConfig{}, opt);
  ASSERT_TRUE(plain.ok() && with_balance.ok());
  EXPECT_LT(with_balance->unsafe_trial_fraction, 0.6 * plain->unsafe_trial_fraction)
      << with_balance->unsafe_trial_fraction << " vs " << plain->unsafe_trial_fraction;
  EXPECT_GT(with_balance->success_rate[0], plain->success_rate[0]);
}

// Full speed, no ramp, safety ignored: the least-squares direction alone closes the error.
TEST(DlsBaseline, LeastSquaresStepReachesAlmostEveryGoal) {
  ReachEnv env(test::defaultRobot(), guided(9));
  const DlsBaseline baseline({1.0, 0});
  Eigen::VectorXd a;
  int reached = 0;
  const int trials = 60;
  for (int t = 0; t < trials; ++t) {
    ASSERT_TRUE(env.reset().ok());
    StepResult r;
    do {
      baseline.act(env, a);
      r = env.step(a);
    } while (!r.truncated && r.distance >= 0.01);
    reached += r.distance < 0.01;
  }
  EXPECT_GE(reached, trials * 9 / 10);
}

TEST(DlsBaseline, EvaluatedOnTheTableIMeasure) {
  EvalOptions opt;
  opt.trials = 40;
  opt.seed = 20240;
  auto rep = evaluateBaseline(DlsBaseline(), test::defaultRobot(), EnvConfig{}, opt);
  ASSERT_TRUE(rep.ok()) << rep.status().message();
  EXPECT_EQ(rep->trials, 40);
  EXPECT_GT(rep->success_rate[0], 0.5);  // a real controller, not a random one
  EXPECT_LE(rep->success_rate[0], 1.0 - rep->unsafe_trial_fraction + 1e-12);
  EXPECT_LE(rep->success_rate[0], rep->success_rate[2]);
  EXPECT_EQ(rep->successful_stable_fraction, 1.0);
}

TEST(DlsBaseline, BadConfigNamesTheField) {
  const DlsBaselineConfig no_speed{0.0, 20}, negative_ramp{0.3, -1};
  EXPECT_NE(no_speed.validate().message().find("baseline.speed"), std::string::npos);
  EXPECT_NE(negative_ramp.validate().message().find("baseline.ramp_steps"), std::string::npos);
}

}  // namespace
}  // namespace poise
