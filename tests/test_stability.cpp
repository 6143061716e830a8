// Stability properties: the support polygon is the hull of both soles; the ZMP of a robot at rest
// equals its CoM projection; the dynamic ZMP of Eq. (3) matches a point-mass model and moves
// against the CoM's acceleration.
#include "common/environment.h"
#include "common/support_polygon.h"
#include "common/zmp.h"
#include "tests/test_support.h"

namespace poise {
namespace {

TEST(SupportPolygon, HullOfPointsIsCounterClockwiseAndDropsInteriorPoints) {
  const SupportPolygon p = SupportPolygon::fromPoints({{0, 0}, {1, 0}, {1, 1}, {0, 1}, {0.5, 0.5}, {0.2, 0.9}});
  ASSERT_EQ(p.vertices().size(), 4u);
  EXPECT_NEAR(p.area(), 1.0, 1e-12);  // positive area: counter-clockwise
  EXPECT_NEAR(p.signedDistance({0.5, 0.5}), 0.5, 1e-12);
  EXPECT_NEAR(p.signedDistance({0.9, 0.5}), 0.1, 1e-12);
  EXPECT_NEAR(p.signedDistance({1.5, 0.5}), -0.5, 1e-12);
  EXPECT_NEAR(p.signedDistance({2.0, 2.0}), -std::sqrt(2.0), 1e-12);  // nearest point is a corner
  EXPECT_TRUE(p.contains({0.5, 0.5}, 0.4));
  EXPECT_FALSE(p.contains({0.5, 0.5}, 0.6));
}

TEST(SupportPolygon, DefaultRobotPolygonSpansBothFeet) {
  const RobotModel& m = *test::defaultRobot();
  KinematicsData data(m);
  forwardKinematics(m, data, m.q_nominal);
  const SupportPolygon p = SupportPolygon::fromFeet(m, data);
  // Two 0.14 x 0.07 soles side by side, 0.1 m between centres: an 8-point hull with 4 vertices.
  ASSERT_EQ(p.vertices().size(), 4u);
  EXPECT_NEAR(p.area(), 0.14 * (0.1 + 0.07), 1e-6);
  for (const Eigen::Vector3d& c : soleCorners(m, data, 1)) EXPECT_NEAR(p.signedDistance(c.head<2>()), 0.0, 1e-9);
}

TEST(Zmp, StaticZmpEqualsComProjection) {
  for (RobotModelPtr m : {test::defaultRobot(), test::havePoppy() ? test::poppyRobot() : nullptr}) {
    if (!m) continue;
    Rng rng(3);
    KinematicsData data(*m);
    ZmpEstimator zmp(*m);
    for (int trial = 0; trial < 10; ++trial) {
      forwardKinematics(*m, data, test::randomConfiguration(*m, rng));
      zmp.reset(*m, data);
      // Holding the pose for several periods: no motion, so Eq. (3) reduces to the CoM.
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector2d z = zmp.update(*m, data, 0.1);
        EXPECT_LT((z - data.com_W.head<2>()).norm(), 1e-12) << m->name;
      }
    }
  }
}

TEST(Zmp, EquationThreeForAnAcceleratedPointMass) {
  const double M = 2.0, h = 0.5;
  const Eigen::Vector3d c(0.01, -0.02, h), a(0.8, -0.3, 0.0), v(0.1, 0.2, 0.0);
  // Point mass: P = M v, L = c x P, so dP = M a and dL = c x (M a) (v x v = 0).
  const Eigen::Vector2d z = zmpFromMomentumRates(M, c, M * a, c.cross(M * a));
  EXPECT_NEAR(z.x(), c.x() - h * a.x() / kGravity, 1e-12);
  EXPECT_NEAR(z.y(), c.y() - h * a.y() / kGravity, 1e-12);
  (void)v;
}

TEST(Zmp, DynamicZmpMatchesPerLinkPointMassesWhenTheTorsoAccelerates) {
  const RobotModel& m = *test::defaultRobot();
  KinematicsData data(m);
  const double dt = 0.05;
  const int abs_y = 0;  // first actuated joint: torso pitch
  ASSERT_EQ(m.joints[m.actuated[abs_y]].name, "abs_y");
  std::vector<Eigen::VectorXd> qs;
  for (int k = 0; k < 6; ++k) {
    Eigen::VectorXd q = m.q_nominal;
    q[m.actuated[abs_y]] = 0.5 * 2.0 * (k * dt) * (k * dt);  // constant angular acceleration of 2 rad/s^2
    qs.push_back(q);
  }
  forwardKinematics(m, data, qs[0]);
  ZmpEstimator zmp(m);
  zmp.reset(m, data);
  std::vector<std::vector<Eigen::Vector3d>> c_links;
  Eigen::Vector2d z;
  for (size_t k = 0; k < qs.size(); ++k) {
    forwardKinematics(m, data, qs[k]);
    c_links.push_back(data.p_W_linkcom);
    z = k == 0 ? staticZmp(data) : zmp.update(m, data, dt);
  }
  // Point-mass model from the same finite differences (ignores the links' own rotational inertia).
  const size_t K = qs.size() - 1;
  Eigen::Vector3d dP = Eigen::Vector3d::Zero(), dL = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < m.links.size(); ++i) {
    const Eigen::Vector3d acc = (c_links[K][i] - 2 * c_links[K - 1][i] + c_links[K - 2][i]) / (dt * dt);
    const Eigen::Vector3d v1 = (c_links[K][i] - c_links[K - 1][i]) / dt, v0 = (c_links[K - 1][i] - c_links[K - 2][i]) / dt;
    dP += m.links[i].mass * acc;
    dL += m.links[i].mass * (c_links[K][i].cross(v1) - c_links[K - 1][i].cross(v0)) / dt;
  }
  const Eigen::Vector2d z_point = zmpFromMomentumRates(m.total_mass, data.com_W, dP, dL);
  const double shift = (z - data.com_W.head<2>()).norm();
  EXPECT_GT(shift, 1e-3);  // the motion matters
  EXPECT_LT((z - z_point).norm(), 0.15 * shift);
  // Bending forward with growing speed pushes the ZMP backwards from the CoM.
  EXPECT_LT(z.x(), data.com_W.x());
}

}  // namespace
}  // namespace poise
