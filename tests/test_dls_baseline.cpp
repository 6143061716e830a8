// DlsBaseline properties: every step respects its ramped speed cap; without the cap the guarded
// layout's least-squares step reaches almost every goal (so the state hands the policy a working
// IK direction); and the evaluation measures the baseline on the same trials and terms as a
// policy (success needs every step safe, so its success is at most its reach).
#include "actor/dls_baseline.h"
#include "actor/evaluation.h"
#include "actor/policy.h"
#include "tests/test_support.h"

namespace poise {
namespace {

EnvConfig guarded(uint64_t seed) {
  EnvConfig c;
  c.seed = seed;
  c.state = "guarded";
  return c;
}

// From rest the cap rises by speed * bound / ramp per step (never above speed * bound), read from
// the last step q - q_prev in the state; far from the goal the step runs at the cap.
TEST(DlsBaseline, StepsStayUnderTheRampedCap) {
  ReachEnv env(test::defaultRobot(), guarded(8));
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
// action, and a constant output adds to it (scaled to the ramp with residual_correction_ramped),
// clipped to the bound (or the ramped cap with residual_clip_to_ramp).
TEST(DlsBaseline, ResidualPolicyAddsItsNetworkToTheBaseline) {
  // A residual policy's base is dls-guarded (its state is the guarded layout).
  const std::string layout = "guarded";
  {
  for (const double limit_gain : {0.0, 0.5}) {
  for (const bool ramp_on_sum : {false, true}) {
  for (const bool clip_to_ramp : {false, true}) {
  for (const bool correction_ramped : {false, true}) {
  EnvConfig ec = guarded(10);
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
  meta.residual_limit_gain = limit_gain;
  meta.residual_ramp_on_sum = ramp_on_sum;
  meta.residual_clip_to_ramp = clip_to_ramp;
  meta.residual_correction_ramped = correction_ramped;
  Eigen::VectorXd offset = Eigen::VectorXd::Zero(n);
  auto zero = Policy::fromLayers(meta, {Layer::linear(Eigen::MatrixXd::Zero(n, S), offset)});
  offset[0] = 0.04;
  offset[1] = -0.001;
  auto shifted = Policy::fromLayers(meta, {Layer::linear(Eigen::MatrixXd::Zero(n, S), offset)});
  ASSERT_TRUE(zero.ok() && shifted.ok()) << zero.status().message();
  DlsBaselineConfig bc;
  bc.balance = true;
  bc.avoid = true;
  bc.limit_gain = limit_gain;
  bc.ramp_on_sum = ramp_on_sum;
  const DlsBaseline baseline(bc);
  Eigen::VectorXd a_base;
  for (int t = 0; t < 30; ++t) {
    baseline.act(env, a_base);
    // Clipped to the bound, or to the base's ramped cap (which the base itself never exceeds but by
    // the rounding of its own scaling to the cap: the clip may move such a joint by an ulp).
    const double clip = clip_to_ramp ? dlsRampCap(env.state().data(), n, env.actionBound(), bc) : env.actionBound();
    EXPECT_EQ(zero->act(env.state()), a_base.cwiseMax(-clip).cwiseMin(clip)) << "step " << t << " " << layout << " limit_gain " << limit_gain;
    EXPECT_LE((zero->act(env.state()) - a_base).cwiseAbs().maxCoeff(), 1e-17);
    EXPECT_LE(a_base.cwiseAbs().maxCoeff(), dlsRampCap(env.state().data(), n, env.actionBound(), bc) + 1e-12);
    // The correction as is, or scaled by the cap over the top speed.
    const double k = correction_ramped ? dlsRampCap(env.state().data(), n, env.actionBound(), bc) / (bc.speed * env.actionBound()) : 1.0;
    const Eigen::VectorXd expected = (a_base + k * offset).cwiseMax(-clip).cwiseMin(clip);
    EXPECT_EQ(shifted->act(env.state()), expected) << "step " << t << " " << layout << " limit_gain " << limit_gain;
    if (env.step(a_base).done) break;
  }
  }
  }
  }
  }
  }
}

// The joint-limit step: zero when no joint is within 0.2 rad of a limit; otherwise it moves the
// joints along room_up - room_down (off their limits) while the hand stays put to first order.
TEST(DlsBaseline, LimitStepBacksOffTheLimitsInTheHandsNullSpace) {
  const auto model = test::defaultRobot();
  EnvConfig ec = guarded(11);
  ReachEnv env(model, ec);
  const int n = env.actionSize();
  // The right elbow straight (its upper limit) and the right shoulder near its lower one.
  Eigen::VectorXd q = model->actuatedConfiguration(model->q_nominal);
  const Eigen::VectorXd lower = model->actuatedLower(), upper = model->actuatedUpper();
  const int elbow = 8, shoulder = 6;  // r_elbow_y, r_shoulder_x (models/poise_humanoid.yaml)
  ASSERT_EQ(model->joints[model->actuated[elbow]].name, "r_elbow_y");
  ASSERT_EQ(model->joints[model->actuated[shoulder]].name, "r_shoulder_x");
  q[elbow] = upper[elbow] - 0.01;
  q[shoulder] = lower[shoulder] + 0.05;
  // Goal at the hand: the hand step is zero and only the limit step acts (no ramp, full speed).
  ASSERT_TRUE(env.resetTo(q, Eigen::Vector3d::Zero()).ok());
  ASSERT_TRUE(env.resetTo(q, env.handPosition()).ok());
  DlsBaselineConfig bc{1.0, 0};
  bc.limit_gain = 0.5;
  Eigen::VectorXd a;
  DlsBaseline(bc).act(env, a);
  const double* s = env.state().data();
  Eigen::VectorXd z(n);
  for (int i = 0; i < n; ++i) z[i] = s[8 * n + 17 + i] - s[9 * n + 17 + i];
  ASSERT_LT(z[elbow], -0.9);
  ASSERT_GT(z[shoulder], 0.7);
  EXPECT_GT(a.dot(z), 0.5 * a.norm() * z.norm()) << a.transpose();  // along the limit gradient
  EXPECT_LT(a[elbow], 0.0);     // the elbow bends
  EXPECT_GT(a[shoulder], 0.0);  // the shoulder leaves its lower limit
  const Eigen::Vector3d p_before = env.handPosition();
  const Eigen::VectorXd q_before = env.q();
  env.step(a);
  const double joint_motion = (env.q() - q_before).norm();
  EXPECT_GT(joint_motion, 0.1 * env.actionBound());
  // Compare with a hand lever of 0.3 m: the null space keeps the hand still to first order.
  EXPECT_LT((env.handPosition() - p_before).norm(), 0.3 * joint_motion / 10) << "joint motion " << joint_motion;
  // Far from every limit (room 1 everywhere) the limit step is zero.
  Eigen::VectorXd state = env.state();
  for (int i = 0; i < n; ++i) state[8 * n + 17 + i] = state[9 * n + 17 + i] = 1.0;
  Eigen::VectorXd with(n), without(n);
  dlsBaseAction(state.data(), n, env.actionBound(), bc, with.data());
  dlsBaseAction(state.data(), n, env.actionBound(), DlsBaselineConfig{1.0, 0}, without.data());
  EXPECT_EQ(with, without);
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

// The guarded layout's environment and its yardstick (CoM step and collision damper).
EnvConfig guardedEnv(uint64_t seed) {
  EnvConfig c = guarded(seed);
  c.state = "guarded";
  return c;
}
DlsBaselineConfig guardedBase(double limit_gain = 0.0) {
  DlsBaselineConfig c;
  c.balance = c.avoid = true;
  c.limit_gain = limit_gain;
  return c;
}

// Where the guarded state's damper acts above its target distance (lo_collision < 0), the action
// keeps g_collision . a >= lo_collision. Returns whether it acted on this state.
bool expectDamperHolds(const ReachEnv& env, const Eigen::VectorXd& a) {
  const int n = env.actionSize();
  const Eigen::VectorXd g = env.state().segment(ReachEnv::collisionOffset(n), n);
  const double lo = env.state()[ReachEnv::collisionOffset(n) + n];
  if (!(lo < 0.0 && g.norm() > 0.0)) return false;
  EXPECT_GE(g.dot(a), lo - 1e-12);
  return true;
}

// The collision damper: every guarded step keeps g_collision . a >= lo_collision where the damper
// acts above its target distance, and on the same trials the guarded yardstick has fewer
// collision-unsafe steps and more successes than the balanced one.
TEST(DlsBaseline, CollisionDamperHoldsAndMakesFewerCollisions) {
  ReachEnv env(test::defaultRobot(), guardedEnv(12));
  const DlsBaseline baseline(guardedBase());
  Eigen::VectorXd a;
  int damped = 0;
  for (int e = 0; e < 30; ++e) {
    ASSERT_TRUE(env.reset().ok());
    StepResult r;
    do {
      baseline.act(env, a);
      damped += expectDamperHolds(env, a);
      r = env.step(a);
    } while (!r.done && !r.truncated);
  }
  EXPECT_GT(damped, 20);
  EvalOptions opt;
  opt.trials = 100;
  opt.seed = 20240;
  DlsBaselineConfig balanced;
  balanced.balance = true;
  auto plain = evaluateBaseline(DlsBaseline(balanced), test::defaultRobot(), EnvConfig{}, opt);
  auto with_damper = evaluateBaseline(baseline, test::defaultRobot(), EnvConfig{}, opt);
  ASSERT_TRUE(plain.ok() && with_damper.ok());
  EXPECT_GT(with_damper->collision_free_fraction, plain->collision_free_fraction);
  EXPECT_GT(with_damper->success_rate[0], plain->success_rate[0]);
}

// The ramp on the summed step: every executed step still stays under the ramped cap read from the
// last step, the damper still holds, and the stall it was made for (held-out trial 64, seed 7: the
// CoM step cancelling the hand step, the cap falling with their sum) is gone. On the same 100
// selection trials it has more successes than the ramp on the hand step.
TEST(DlsBaseline, RampOnTheSumKeepsTheCapAndEndsTheBalanceStall) {
  ReachEnv env(test::defaultRobot(), guardedEnv(7));
  const DlsBaselineConfig hand_first = guardedBase(0.75);
  DlsBaselineConfig on_sum = hand_first;
  on_sum.ramp_on_sum = true;
  const double top = on_sum.speed * env.actionBound();
  Eigen::VectorXd a;
  for (int trial = 0; trial <= 64; ++trial) {
    ASSERT_TRUE(env.reset().ok());
    if (trial % 8 != 0 && trial != 64) continue;
    const Eigen::VectorXd q_start = env.q();
    const Eigen::Vector3d goal = env.goal();
    double final_error[2] = {0, 0};
    bool safe[2] = {true, true};
    for (int k = 0; k < 2; ++k) {
      ASSERT_TRUE(env.resetTo(q_start, goal).ok());
      const DlsBaseline baseline(k == 0 ? hand_first : on_sum);
      StepResult r;
      double last = 0.0;
      do {
        baseline.act(env, a);
        if (k == 1) {
          EXPECT_LE(a.cwiseAbs().maxCoeff(), std::min(top, last + top / on_sum.ramp_steps) + 1e-12) << "trial " << trial;
          expectDamperHolds(env, a);
        }
        const Eigen::VectorXd q_before = env.q();
        r = env.step(a);
        last = (env.q() - q_before).cwiseAbs().maxCoeff();
        safe[k] = safe[k] && r.stable && r.collision_free;
      } while (!r.done && !r.truncated);
      final_error[k] = r.distance;
    }
    if (trial == 64) {
      EXPECT_TRUE(safe[0] && safe[1]);
      EXPECT_GT(final_error[0], 0.1);   // the stall: 21 cm short after 150 safe steps
      EXPECT_LT(final_error[1], 0.01);  // reached
    }
  }
  EvalOptions opt;
  opt.trials = 100;
  opt.seed = 20240;
  auto before = evaluateBaseline(DlsBaseline(hand_first), test::defaultRobot(), EnvConfig{}, opt);
  auto after = evaluateBaseline(DlsBaseline(on_sum), test::defaultRobot(), EnvConfig{}, opt);
  ASSERT_TRUE(before.ok() && after.ok());
  EXPECT_GT(after->success_rate[0], before->success_rate[0]) << after->success_rate[0] << " vs " << before->success_rate[0];
}

// Full speed, no ramp, safety ignored: the least-squares direction alone closes the error.
TEST(DlsBaseline, LeastSquaresStepReachesAlmostEveryGoal) {
  ReachEnv env(test::defaultRobot(), guarded(9));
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
  const DlsBaselineConfig no_speed{0.0, 20}, negative_ramp{0.3, -1}, huge_limit_gain{0.5, 20, false, 3.0},
      avoid_alone{0.5, 20, false, 0.0, true};
  EXPECT_NE(no_speed.validate().message().find("baseline.speed"), std::string::npos);
  EXPECT_NE(negative_ramp.validate().message().find("baseline.ramp_steps"), std::string::npos);
  EXPECT_NE(huge_limit_gain.validate().message().find("baseline.limit_gain"), std::string::npos);
  EXPECT_NE(avoid_alone.validate().message().find("baseline.avoid"), std::string::npos);
}

}  // namespace
}  // namespace poise
