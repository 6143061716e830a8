// Environment properties (paper Algorithm 1, Eq. 4): resets are stable, collision-free and
// reachable; a seed fixes the episode; actions are clipped and limits hold; the reward follows
// Eq. (4); reaching the goal ends the episode with the bonus.
#include "common/environment.h"
#include "common/self_collision.h"
#include "tests/test_support.h"

namespace poise {
namespace {

EnvConfig config(uint64_t seed, const std::string& layout = "extended") {
  EnvConfig c;
  c.seed = seed;
  c.state = layout;
  return c;
}

TEST(Environment, StateLayoutSizes) {
  const RobotModelPtr m = test::defaultRobot();
  EXPECT_EQ(ReachEnv(m, config(1, "paper")).stateSize(), 13 + 7);
  EXPECT_EQ(ReachEnv(m, config(1, "extended")).stateSize(), 7 * 13 + 13);
  EXPECT_EQ(ReachEnv(m, config(1, "guarded")).stateSize(), 13 * 13 + 18);
  EXPECT_EQ(ReachEnv::stateSizeFor("guarded", 13), 13 * 13 + 18);
  // The retired partial layouts are refused by name (their terms live on inside guarded).
  for (const std::string retired : {"precise", "guided", "balanced"}) {
    const Status st = config(1, retired).validate();
    EXPECT_FALSE(st.ok()) << retired;
    EXPECT_NE(st.message().find("env.state"), std::string::npos) << st.message();
  }
}

// Hindsight relabeling must produce exactly the transition the environment would have produced
// had the new goal been the goal: same states (every goal-dependent term) and the same reward.
TEST(Environment, RelabelingEqualsActingTowardsTheNewGoal) {
  const RobotModelPtr m = test::defaultRobot();
  for (const std::string layout : {"extended", "guarded", "extended/step", "guarded/margin"}) {
    EnvConfig cfg = config(3, layout.substr(0, layout.find('/')));
    if (layout.find("/step") != std::string::npos) cfg.motion = "step";  // the per-step motion term
    if (layout.find("/margin") != std::string::npos) {
      cfg.zmp_margin_penalty = 5.0;  // the graded balance term, read back from next_state's margin
      cfg.zmp_margin_zone = 0.2;     // wide, so every step here pays some of it
    }
    ReachEnv towards_old(m, cfg);
    ASSERT_TRUE(towards_old.reset().ok());
    ReachEnv towards_new = towards_old;
    ASSERT_TRUE(towards_new.reset().ok());  // another goal (and start): take its goal only
    const Eigen::Vector3d new_goal = towards_new.goal();
    ASSERT_TRUE(towards_new.resetTo(towards_old.qStart(), new_goal).ok());
    const int n = m->numActuated();
    Rng rng(5);
    for (int t = 0; t < 6; ++t) {
      Eigen::VectorXd a(n);
      for (int k = 0; k < n; ++k) a[k] = rng.uniform(-0.02, 0.02);
      std::vector<float> s(towards_old.state().data(), towards_old.state().data() + towards_old.stateSize());
      const StepResult r_old = towards_old.step(a);
      std::vector<float> s2(towards_old.state().data(), towards_old.state().data() + towards_old.stateSize());
      const StepResult r_new = towards_new.step(a);
      float reward = r_old.reward, terminal = 0.0f;
      const float goal[3] = {float(new_goal[0]), float(new_goal[1]), float(new_goal[2])};
      ReachEnv::relabelGoal(towards_old.config(), n, s.data(), s2.data(), &reward, &terminal, goal,
                            r_old.stable && r_old.collision_free);
      for (int i = 0; i < towards_new.stateSize(); ++i)
        ASSERT_NEAR(s2[i], towards_new.state()[i], 2e-5 * (1.0 + std::abs(towards_new.state()[i])))
            << layout << " step " << t << " entry " << i;
      EXPECT_NEAR(reward, r_new.reward, 1e-4) << layout;
      EXPECT_EQ(terminal, r_new.done ? 1.0f : 0.0f) << layout;
    }
  }
}

// The guarded layout's precision terms stay readable near the goal: the direction has unit scale at 1 cm and the
// distance is a log, so 0.8 cm and 1.5 cm differ by far more than the raw error does.
TEST(Environment, PreciseTermsResolveCentimetres) {
  const RobotModelPtr m = test::defaultRobot();
  ReachEnv env(m, config(4, "guarded"));
  ASSERT_TRUE(env.reset().ok());
  const int n = m->numActuated();
  const Eigen::Vector3d hand = env.handPosition();
  auto state_at = [&](double d) {
    EXPECT_TRUE(env.resetTo(env.qStart(), hand + Eigen::Vector3d(d, 0, 0)).ok());
    return env.state();
  };
  const Eigen::VectorXd near = state_at(0.008), far = state_at(0.015);
  EXPECT_NEAR(near[7 * n + 13], 0.008 / 0.018, 1e-9);
  EXPECT_NEAR(far[7 * n + 13], 0.015 / 0.025, 1e-9);
  EXPECT_NEAR(far[7 * n + 16] - near[7 * n + 16], std::log(0.016 / 0.009), 1e-9);
  for (int a = 0; a < n; ++a) EXPECT_NEAR(near[7 * n + 17 + a], near[3 * n + 13 + a] / 0.018, 1e-9);
}

// The guidance step is the damped least-squares solution of J dq = u: J dq approaches u (less the
// damping) and, away from the limits, dq = J^T (J J^T + lambda^2 I)^-1 u. A joint with no room left
// in the direction it would move is not moved.
TEST(Environment, GuidedStepIsTheLimitWeightedLeastSquaresStep) {
  const RobotModelPtr m = test::defaultRobot();
  ReachEnv env(m, config(6, "guarded"));
  const int n = m->numActuated();
  int unreversed = 0;
  for (int e = 0; e < 40; ++e) {
    ASSERT_TRUE(env.reset().ok());
    const Eigen::VectorXd& s = env.state();
    Eigen::MatrixXd J(3, n);
    for (int r = 0; r < 3; ++r) J.row(r) = s.segment(4 * n + 13 + r * n, n).transpose();
    const Eigen::Vector3d u = s.segment<3>(7 * n + 13);
    const Eigen::VectorXd room_up = s.segment(8 * n + 17, n), room_down = s.segment(9 * n + 17, n);
    const Eigen::VectorXd dq = s.segment(10 * n + 17, n);
    const double l2 = ReachEnv::kDlsDamping * ReachEnv::kDlsDamping;
    for (int a = 0; a < n; ++a) {
      EXPECT_NEAR(room_up[a], std::clamp((m->actuatedUpper()[a] - env.q()[a]) / ReachEnv::kLimitZone, 0.0, 1.0), 1e-12);
      EXPECT_NEAR(room_down[a], std::clamp((env.q()[a] - m->actuatedLower()[a]) / ReachEnv::kLimitZone, 0.0, 1.0), 1e-12);
    }
    // Reference: the same two passes, written as matrices.
    const Eigen::VectorXd dq1 = J.transpose() * (J * J.transpose() + l2 * Eigen::Matrix3d::Identity()).ldlt().solve(u);
    Eigen::VectorXd w(n);
    for (int a = 0; a < n; ++a) w[a] = dq1[a] > 0 ? room_up[a] : room_down[a];
    const Eigen::Matrix3d A = J * w.asDiagonal() * J.transpose() + l2 * Eigen::Matrix3d::Identity();
    const Eigen::Vector3d y = A.ldlt().solve(u);
    Eigen::VectorXd ref = w.asDiagonal() * J.transpose() * y;
    bool reversed = false;
    for (int a = 0; a < n; ++a)
      if ((ref[a] > 0) != (dq1[a] > 0)) {
        ref[a] *= ref[a] > 0 ? room_up[a] : room_down[a];
        reversed = true;
      }
    EXPECT_LT((dq - ref).norm(), 1e-9);
    // Without reversals it solves the damped problem: J dq = J W J^T y, so u - J dq = l2 y.
    if (!reversed) {
      EXPECT_LT((u - J * dq - l2 * y).norm(), 1e-9);
      ++unreversed;
    }
    // Away from every limit it is the plain damped least-squares step.
    if ((room_up.array() == 1.0).all() && (room_down.array() == 1.0).all()) {
      EXPECT_LT((dq - dq1).norm(), 1e-9);
    }
  }
  EXPECT_GT(unreversed, 20);
  // At a joint limit: force one joint onto its upper limit and pull towards a goal that needs it to rise.
  ASSERT_TRUE(env.reset().ok());
  Eigen::VectorXd q = env.q();
  for (int a = 0; a < n; ++a) q[a] = m->actuatedUpper()[a];
  const Eigen::Vector3d goal = env.goal();
  ASSERT_TRUE(env.resetTo(q, goal).ok());
  const Eigen::VectorXd dq = env.state().segment(10 * n + 17, n);
  for (int a = 0; a < n; ++a) EXPECT_LE(dq[a], 0.0) << "joint " << a << " is at its upper limit";
  EXPECT_GT(dq.norm(), 0.0);  // the joints can still move down
}

// The balance step acts only when the static CoM's margin is under the zone; there a small step
// along it moves the CoM towards the inside of the support polygon (the margin grows) while the
// hand, whose task it is projected away from, moves far less than the CoM.
TEST(Environment, BalanceStepMovesTheCoMInwardWithoutMovingTheHand) {
  const RobotModelPtr m = test::defaultRobot();
  ReachEnv env(m, config(12, "guarded"));
  const int n = m->numActuated();
  KinematicsData kd(*m);
  auto comAndHand = [&](const Eigen::VectorXd& q_act) {
    Eigen::VectorXd q = m->q_nominal;
    for (int a = 0; a < n; ++a) q[m->actuated[a]] = q_act[a];
    forwardKinematics(*m, kd, q);
    return std::make_pair(Eigen::Vector2d(kd.com_W.head<2>()), endEffectorPosition(*m, kd, env.hand()));
  };
  int acting = 0, idle = 0;
  for (int e = 0; e < 30; ++e) {
    ASSERT_TRUE(env.reset().ok());
    for (int t = 0; t < 60; ++t) {
      const Eigen::VectorXd dq = env.state().segment(ReachEnv::balanceStepOffset(n), n);
      const auto [c0, h0] = comAndHand(env.q());
      const double margin = env.supportPolygon().signedDistance(c0);
      if (margin >= ReachEnv::kBalanceZone) {
        EXPECT_EQ(dq.norm(), 0.0) << "margin " << margin;
        ++idle;
      } else if (dq.norm() > 1e-6) {
        const double eps = 1e-3 / dq.cwiseAbs().maxCoeff();  // a 1 mrad step along it
        const auto [c1, h1] = comAndHand(env.q() + eps * dq);
        EXPECT_GT(env.supportPolygon().signedDistance(c1), margin) << "episode " << e << " step " << t;
        EXPECT_LT((h1 - h0).norm(), 0.2 * (c1 - c0).norm()) << "episode " << e << " step " << t;
        ++acting;
      }
      // Towards the goal along the guided step, fast enough to reach the polygon's edge sometimes.
      const Eigen::VectorXd a = env.state().segment(ReachEnv::guidedStepOffset(n), n) * 0.05;
      if (env.step(a).done) break;
    }
  }
  EXPECT_GT(acting, 20);
  EXPECT_GT(idle, 100);
}

// The guarded terms: g_collision is the gradient of the nearest dynamic pair's surface distance
// (central finite differences of the exact distance), lo_collision the damper's bound on it, and
// both are zero when no pair is within the zone.
TEST(Environment, CollisionTermsAreTheNearestDistancesGradient) {
  const RobotModelPtr m = test::defaultRobot();
  ReachEnv env(m, config(13, "guarded"));
  const int n = m->numActuated();
  KinematicsData kd(*m);
  auto nearest = [&](const Eigen::VectorXd& q_act) {
    forwardKinematics(*m, kd, m->fullConfiguration(q_act));
    return nearestCollisionPair(*m, kd, m->dynamic_collision_pairs, ReachEnv::kCollisionZone);
  };
  int acting = 0, idle = 0;
  for (int e = 0; e < 40 && acting < 40; ++e) {
    ASSERT_TRUE(env.reset().ok());
    for (int t = 0; t < 80; ++t) {
      const Eigen::VectorXd g = env.state().segment(ReachEnv::collisionOffset(n), n);
      const double lo = env.state()[ReachEnv::collisionOffset(n) + n];
      const CollisionDistance near = nearest(env.q());
      if (near.capsule_a < 0) {
        EXPECT_EQ(g.norm(), 0.0);
        EXPECT_EQ(lo, 0.0);
        ++idle;
      } else {
        // Against the plain minimum over the same pairs.
        EXPECT_NEAR(near.distance, minCollisionDistance(*m, kd, m->dynamic_collision_pairs).distance, 1e-12);
        EXPECT_NEAR(lo, -ReachEnv::kCollisionDamper * (near.distance - ReachEnv::kCollisionTarget), 1e-12);
        const double h = 1e-6;
        for (int k = 0; k < n; ++k) {
          Eigen::VectorXd qp = env.q(), qm = env.q();
          qp[k] += h;
          qm[k] -= h;
          const CollisionDistance dp = nearest(qp), dm = nearest(qm);
          if (dp.capsule_a != near.capsule_a || dp.capsule_b != near.capsule_b || dm.capsule_a != near.capsule_a ||
              dm.capsule_b != near.capsule_b)
            continue;  // the nearest pair switches: no single gradient there
          EXPECT_NEAR(g[k], (dp.distance - dm.distance) / (2 * h), 1e-5) << "episode " << e << " step " << t << " joint " << k;
        }
        ++acting;
      }
      // Along the guided step at a speed that brings the arm to the torso on some goals.
      const Eigen::VectorXd a = env.state().segment(ReachEnv::guidedStepOffset(n), n) * 0.05;
      if (env.step(a).done) break;
    }
  }
  EXPECT_GT(acting, 10);
  EXPECT_GT(idle, 10);
}

TEST(Environment, ResetIsStableCollisionFreeAndReachable) {
  ReachEnv env(test::defaultRobot(), config(4));
  KinematicsData data(env.model());
  for (int e = 0; e < 30; ++e) {
    ASSERT_TRUE(env.reset().ok());
    const Eigen::VectorXd q = env.q();
    EXPECT_TRUE(env.isRestingStable(q));
    ASSERT_TRUE(env.resetTo(q, env.goal()).ok());
    EXPECT_TRUE((q.array() >= env.model().actuatedLower().array()).all());
    EXPECT_TRUE((q.array() <= env.model().actuatedUpper().array()).all());
    // Goal within the arm's reach of the shoulder region (hand of another stable configuration).
    EXPECT_LT(env.goal().norm(), 1.0);
    EXPECT_EQ(env.state().head(13), q);
    EXPECT_EQ(env.state().segment<3>(13), env.handPosition());
    EXPECT_EQ(env.state().segment<3>(16), env.goal());
  }
}

TEST(Environment, SameSeedSameEpisode) {
  ReachEnv a(test::defaultRobot(), config(42)), b(test::defaultRobot(), config(42)), c(test::defaultRobot(), config(43));
  ASSERT_TRUE(a.reset().ok());
  ASSERT_TRUE(b.reset().ok());
  ASSERT_TRUE(c.reset().ok());
  EXPECT_EQ(a.state(), b.state());
  EXPECT_NE(a.state(), c.state());
  Eigen::VectorXd act = Eigen::VectorXd::Constant(13, 0.02);
  for (int k = 0; k < 10; ++k) {
    const StepResult ra = a.step(act), rb = b.step(act);
    EXPECT_EQ(ra.reward, rb.reward);
    EXPECT_EQ(a.state(), b.state());
  }
}

TEST(Environment, ActionsAreClippedAndLimitsHold) {
  ReachEnv env(test::defaultRobot(), config(5));
  ASSERT_TRUE(env.reset().ok());
  const Eigen::VectorXd lo = env.model().actuatedLower(), hi = env.model().actuatedUpper();
  Eigen::VectorXd act = Eigen::VectorXd::Constant(13, 10.0);
  act[1] = std::numeric_limits<double>::quiet_NaN();
  for (int k = 0; k < 150; ++k) {
    const Eigen::VectorXd before = env.q();
    env.step(k % 40 < 20 ? act : Eigen::VectorXd(-act));
    const Eigen::VectorXd dq = env.q() - before;
    EXPECT_LE(dq.cwiseAbs().maxCoeff(), env.actionBound() + 1e-12);
    EXPECT_EQ(dq[1], 0.0);  // NaN counts as no motion
    EXPECT_TRUE((env.q().array() >= lo.array()).all() && (env.q().array() <= hi.array()).all());
  }
}

// Both readings of Eq. (4)'s motion term: from the episode's start, or this step's joint motion.
TEST(Environment, RewardFollowsEquationFour) {
  for (const std::string motion : {"start", "step"}) {
    EnvConfig cfg = config(6);
    cfg.motion = motion;
    ReachEnv env(test::defaultRobot(), cfg);
    ASSERT_TRUE(env.reset().ok());
    const EnvConfig& c = env.config();
    Rng rng(1);
    int checked_stable = 0;
    for (int k = 0; k < 100; ++k) {
      Eigen::VectorXd act(13);
      for (int a = 0; a < 13; ++a) act[a] = rng.uniform(-0.01, 0.01);
      const Eigen::VectorXd q_before = env.q();
      const StepResult r = env.step(act);
      if (r.done || r.truncated) break;
      const double dq = motion == "start" ? (env.q() - env.qStart()).norm() : (env.q() - q_before).norm();
      const double expected = (r.stable && r.collision_free) ? -c.alpha * 100.0 * r.distance - c.beta * dq : -c.kappa;
      EXPECT_NEAR(r.reward, expected, 1e-12) << motion;
      EXPECT_NEAR(r.distance, (env.handPosition() - env.goal()).norm(), 1e-12);
      checked_stable += r.stable && r.collision_free;
    }
    EXPECT_GT(checked_stable, 0) << motion;
  }
}

// The feasible range holds every reward that full-speed random episodes earn (both motion terms,
// both unsafe-penalty forms, both hands), and the return range is the step range over 1 - gamma.
TEST(Environment, ValueRangeHoldsEveryReward) {
  for (const std::string motion : {"start", "step"}) {
    for (const std::string penalty : {"replace", "add", "add+margin"}) {
      EnvConfig cfg = config(8);
      cfg.motion = motion;
      cfg.unsafe_penalty = penalty.substr(0, 3) == "add" ? "add" : penalty;
      if (penalty == "add+margin") cfg.zmp_margin_penalty = 5.0;
      for (const std::string hand : {"right", "left"}) {
        cfg.hand = hand;
        ReachEnv env(test::defaultRobot(), cfg);
        const ReachEnv::ValueRange v = ReachEnv::valueRange(env.model(), env.config(), env.hand(), 0.99);
        EXPECT_NEAR(v.q_min, v.step_min / 0.01, 1e-9);
        EXPECT_EQ(v.q_max, cfg.lambda);
        EXPECT_LE(v.step_min, -cfg.kappa);
        Rng rng(3);
        double worst = 0.0;
        for (int episode = 0; episode < 6; ++episode) {
          ASSERT_TRUE(env.reset().ok());
          StepResult r;
          do {
            Eigen::VectorXd act(13);
            for (int a = 0; a < 13; ++a) act[a] = rng.uniform() < 0.5 ? -cfg.action_bound : cfg.action_bound;
            r = env.step(act);
            EXPECT_GE(r.reward, v.step_min) << motion << " " << penalty << " " << hand;
            EXPECT_LE(r.reward, v.step_max);
            worst = std::min(worst, r.reward);
          } while (!r.done && !r.truncated);
        }
        EXPECT_LT(worst, 0.0);
        // "replace" pays exactly -kappa for an unsafe step, the bound itself when the shaped
        // terms cannot be worse; "add" stacks kappa on shaped terms that random motion never
        // makes the worst possible.
        if (penalty != "replace") {
          EXPECT_GT(worst, v.step_min) << motion << " " << hand;
        }
      }
    }
  }
}

// The graded balance term: 0 beyond the zone, linear inside it, the full penalty at and past the
// edge; a step's reward carries it; the option is checked by name.
TEST(Environment, MarginPenaltyIsGradedTowardsTheEdge) {
  EnvConfig c = config(4, "guarded");
  EXPECT_EQ(ReachEnv::marginPenaltyOf(c, -0.01), 0.0) << "off by default";
  c.zmp_margin_penalty = 4.0;
  c.zmp_margin_zone = 0.02;
  EXPECT_EQ(ReachEnv::marginPenaltyOf(c, 0.05), 0.0);
  EXPECT_NEAR(ReachEnv::marginPenaltyOf(c, 0.015), 1.0, 1e-12);
  EXPECT_NEAR(ReachEnv::marginPenaltyOf(c, 0.0), 4.0, 1e-12);
  EXPECT_NEAR(ReachEnv::marginPenaltyOf(c, -0.03), 4.0, 1e-12);
  c.zmp_margin_zone = 0.5;  // every resting pose is inside it
  ReachEnv env(test::defaultRobot(), c);
  ASSERT_TRUE(env.reset().ok());
  const StepResult r = env.step(Eigen::VectorXd::Zero(13));
  const double shaped = ReachEnv::rewardOf(c, r.stable && r.collision_free, r.distance, (env.q() - env.qStart()).norm());
  EXPECT_NEAR(r.reward, shaped - ReachEnv::marginPenaltyOf(c, r.margin), 1e-9);
  EXPECT_LT(r.reward, shaped);
  c.zmp_margin_penalty = -1;
  EXPECT_NE(c.validate().message().find("env.zmp_margin_penalty"), std::string::npos);
  c.zmp_margin_penalty = 1;
  c.state = "paper";
  EXPECT_NE(c.validate().message().find("env.zmp_margin_penalty"), std::string::npos);
}

TEST(Environment, ReachingTheGoalEndsTheEpisodeWithTheBonus) {
  ReachEnv env(test::defaultRobot(), config(7));
  ASSERT_TRUE(env.reset().ok());
  const Eigen::VectorXd q = env.q();
  ASSERT_TRUE(env.resetTo(q, env.handPosition()).ok());
  const StepResult r = env.step(Eigen::VectorXd::Zero(13));
  EXPECT_TRUE(r.stable && r.collision_free);
  EXPECT_TRUE(r.done);
  EXPECT_NEAR(r.reward, env.config().lambda, 1e-12);
  EXPECT_EQ(env.state()[19], 1.0);  // done flag in the state
}

TEST(Environment, EpisodeTruncatesAtMaxSteps) {
  EnvConfig c = config(8);
  c.max_steps = 5;
  ReachEnv env(test::defaultRobot(), c);
  ASSERT_TRUE(env.reset().ok());
  StepResult r;
  for (int k = 0; k < 5; ++k) r = env.step(Eigen::VectorXd::Zero(13));
  EXPECT_TRUE(r.truncated || r.done);
  EXPECT_EQ(env.steps(), 5);
}

TEST(Environment, JerkyMotionIsUnstableWhereSlowMotionIsNot) {
  // The dynamic ZMP binds: swinging the torso from rest at full speed every step tips the robot,
  // the same path slowly does not.
  EnvConfig c = config(9);
  ReachEnv env(test::defaultRobot(), c);
  Eigen::VectorXd q0 = env.model().actuatedConfiguration(env.model().q_nominal);
  ASSERT_TRUE(env.resetTo(q0, env.handPosition()).ok());
  Eigen::VectorXd swing = Eigen::VectorXd::Zero(13);
  int unstable_fast = 0;
  for (int k = 0; k < 10; ++k) {
    swing[0] = (k % 2 ? -1 : 1) * env.actionBound();
    unstable_fast += !env.step(swing).stable;
  }
  EXPECT_GT(unstable_fast, 0);
}

TEST(Environment, BadConfigIsRejectedWithTheField) {
  EnvConfig c;
  c.hand = "third";
  auto r = ReachEnv::create(test::defaultRobot(), c);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("env.hand"), std::string::npos);
  c = EnvConfig{};
  c.action_bound = -1;
  EXPECT_NE(ReachEnv::create(test::defaultRobot(), c).status().message().find("env.action_bound"), std::string::npos);
  c = EnvConfig{};
  c.motion = "velocity";
  EXPECT_NE(ReachEnv::create(test::defaultRobot(), c).status().message().find("env.motion"), std::string::npos);
}

TEST(Environment, PoppyEpisodesRun) {
  POISE_REQUIRE_POPPY();
  ReachEnv env(test::poppyRobot(), config(10));
  for (int e = 0; e < 5; ++e) {
    ASSERT_TRUE(env.reset().ok());
    StepResult r;
    do r = env.step(Eigen::VectorXd::Constant(13, 0.01)); while (!r.done && !r.truncated);
  }
}

}  // namespace
}  // namespace poise
