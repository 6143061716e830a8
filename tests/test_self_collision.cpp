// Self-collision properties: segment distances on known cases; the shipped poses are free; a hand
// driven into the torso collides, and the distance changes sign exactly when capsules meet.
#include "common/environment.h"
#include "common/self_collision.h"
#include "tests/test_support.h"

namespace poise {
namespace {

TEST(SegmentDistance, KnownCases) {
  using V = Eigen::Vector3d;
  EXPECT_NEAR(segmentSegmentDistance(V(0, 0, 0), V(1, 0, 0), V(0, 1, 0), V(1, 1, 0)), 1.0, 1e-12);  // parallel
  EXPECT_NEAR(segmentSegmentDistance(V(0, 0, 0), V(1, 0, 0), V(0.5, -1, 1), V(0.5, 1, 1)), 1.0, 1e-12);  // crossing
  EXPECT_NEAR(segmentSegmentDistance(V(0, 0, 0), V(1, 0, 0), V(3, 0, 0), V(4, 0, 0)), 2.0, 1e-12);  // collinear
  EXPECT_NEAR(segmentSegmentDistance(V(0, 0, 0), V(0, 0, 0), V(0, 3, 4), V(0, 3, 4)), 5.0, 1e-12);  // points
  EXPECT_NEAR(segmentSegmentDistance(V(0, 0, 0), V(1, 0, 0), V(2, 1, 0), V(3, 5, 0)), std::sqrt(2.0), 1e-12);  // end points
}

TEST(SegmentDistance, AgreesWithDenseSampling) {
  Rng rng(9);
  for (int t = 0; t < 200; ++t) {
    Eigen::Vector3d p[4];
    for (auto& x : p) x = Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    double best = 1e9;
    for (int i = 0; i <= 200; ++i)
      for (int j = 0; j <= 200; ++j)
        best = std::min(best, ((p[0] + (p[1] - p[0]) * (i / 200.0)) - (p[2] + (p[3] - p[2]) * (j / 200.0))).norm());
    const double d = segmentSegmentDistance(p[0], p[1], p[2], p[3]);
    EXPECT_LE(d, best + 1e-12);
    EXPECT_GT(d, best - 0.01);
  }
}

TEST(SelfCollision, ShippedPosesAreCollisionFree) {
  for (RobotModelPtr m : {test::defaultRobot(), test::havePoppy() ? test::poppyRobot() : nullptr}) {
    if (!m) continue;
    KinematicsData data(*m);
    forwardKinematics(*m, data, m->q_nominal);
    const CollisionDistance c = minCollisionDistance(*m, data, m->collision_pairs);
    EXPECT_GT(c.distance, 0.0) << m->name << ": " << m->links[m->capsules[c.capsule_a].link].name << " vs "
                               << m->links[m->capsules[c.capsule_b].link].name;
    EXPECT_TRUE(collisionFree(*m, data, m->dynamic_collision_pairs));
  }
}

// Sweeps the right elbow and shoulder until the forearm enters the torso; checks that the cheap
// test and the exact distance agree all along the way, and that contact is with the torso.
TEST(SelfCollision, HandDrivenIntoTheTorsoCollides) {
  const RobotModel& m = *test::defaultRobot();
  KinematicsData data(m);
  Eigen::VectorXd q = m.q_nominal;
  const int shoulder_x = m.findJoint("r_shoulder_x"), arm_z = m.findJoint("r_arm_z"), elbow = m.findJoint("r_elbow_y"),
            shoulder_y = m.findJoint("r_shoulder_y");
  q[shoulder_y] = -0.8;  // arm forward
  q[shoulder_x] = 0.15;  // and slightly inward
  q[arm_z] = 1.6;        // upper arm rotated so the elbow bends towards the body's mid-line
  bool free_seen = false, hit_torso = false;
  for (double e = 0.0; e >= -2.3; e -= 0.05) {
    q[elbow] = e;
    forwardKinematics(m, data, q);
    const CollisionDistance c = minCollisionDistance(m, data, m.collision_pairs);
    EXPECT_EQ(collisionFree(m, data, m.dynamic_collision_pairs), c.distance >= 0.0) << "elbow " << e;
    if (c.distance > 0) free_seen = true;
    if (c.distance < 0) {
      const std::string a = m.links[m.capsules[c.capsule_a].link].name, b = m.links[m.capsules[c.capsule_b].link].name;
      if ((a == "chest" || a == "spine" || a == "abdomen" || a == "pelvis") && b.rfind("r_", 0) == 0) hit_torso = true;
    }
  }
  EXPECT_TRUE(free_seen);
  EXPECT_TRUE(hit_torso) << "the sweep never drove the right arm into the torso";
}

}  // namespace
}  // namespace poise
