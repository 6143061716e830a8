// Robot description: the shipped default robot and Poppy load with the documented facts; bad
// configs fail with errors that name the file and the field.
#include <Eigen/Eigenvalues>
#include <fstream>
#include <iterator>

#include "common/kinematics.h"
#include "tests/test_support.h"

namespace poise {
namespace {

using test::defaultRobot;

TEST(RobotModel, DefaultRobotIsThePapersHumanoid) {
  auto m = defaultRobot();
  ASSERT_TRUE(m);
  EXPECT_EQ(m->dof(), 27);
  EXPECT_EQ(m->numActuated(), 13);
  EXPECT_GE(m->total_mass, 3.0);
  EXPECT_LE(m->total_mass, 5.0);
  KinematicsData data(*m);
  forwardKinematics(*m, data, Eigen::VectorXd::Zero(m->dof()));
  const double height = robotHeight(*m, data);
  EXPECT_GE(height, 0.82);
  EXPECT_LE(height, 0.86);
  // Upper body heavier than the legs, as on a small humanoid with its battery in the chest.
  double legs = 0.0;
  for (const Link& l : m->links)
    if (l.name.rfind("r_", 0) == 0 || l.name.rfind("l_", 0) == 0)
      if (l.name.find("hip") != std::string::npos || l.name.find("thigh") != std::string::npos ||
          l.name.find("shin") != std::string::npos || l.name.find("ankle") != std::string::npos ||
          l.name.find("foot") != std::string::npos)
        legs += l.mass;
  EXPECT_LT(legs, 0.5 * m->total_mass);
  for (const Link& l : m->links) {
    EXPECT_GT(l.mass, 0.0) << l.name;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(l.inertia_L);
    EXPECT_GT(es.eigenvalues().minCoeff(), 0.0) << l.name;
  }
  EXPECT_EQ(m->end_effectors.size(), 2u);
  EXPECT_FALSE(m->dynamic_collision_pairs.empty());
}

TEST(RobotModel, PoppyLoadsWithItsInertialMass) {
  POISE_REQUIRE_POPPY();
  auto m = test::poppyRobot();
  ASSERT_TRUE(m);
  EXPECT_EQ(m->dof(), 25);
  EXPECT_EQ(m->links.size(), 26u);
  EXPECT_EQ(m->numActuated(), 13);
  EXPECT_NEAR(m->total_mass, 2.6075, 5e-5);
  // The config's limit overrides replace the file's values.
  EXPECT_DOUBLE_EQ(m->joints[m->findJoint("l_knee_y")].lower, -2.3387);
}

class BadConfig : public ::testing::Test {
 protected:
  std::string write(const std::string& yaml) {
    // One file per test: ctest runs the tests of this suite in parallel.
    const std::string path = ::testing::TempDir() + "/bad_robot_" +
                             ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".yaml";
    std::ofstream(path) << yaml;
    return path;
  }
  // The default config with one line replaced.
  std::string defaultWith(const std::string& key, const std::string& line) {
    std::ifstream in(test::defaultRobotPath());
    std::string text, l;
    while (std::getline(in, l)) {
      if (l.rfind(key, 0) == 0) l = line;
      if (l.rfind("urdf:", 0) == 0) l = "urdf: " + std::string(POISE_MODELS_DIR) + "/poise_humanoid.urdf";
      text += l + "\n";
    }
    return write(text);
  }
  std::string errorOf(const std::string& path) {
    auto r = loadRobotModel(path);
    EXPECT_FALSE(r.ok());
    return r.ok() ? "" : r.status().message();
  }
};

TEST_F(BadConfig, MissingFileNamesThePath) { EXPECT_NE(errorOf("/nonexistent/robot.yaml").find("/nonexistent/robot.yaml"), std::string::npos); }

TEST_F(BadConfig, YamlSyntaxErrorGivesTheLine) { EXPECT_NE(errorOf(write("name: [unclosed\n")).find("line"), std::string::npos); }

TEST_F(BadConfig, UnknownActuatedJointIsNamed) {
  const std::string e = errorOf(defaultWith("actuated_joints:", "actuated_joints: [abs_y, no_such_joint]"));
  EXPECT_NE(e.find("actuated_joints[1]"), std::string::npos) << e;
  EXPECT_NE(e.find("no_such_joint"), std::string::npos) << e;
}

TEST_F(BadConfig, LegJointCannotBeActuated) {
  const std::string e = errorOf(defaultWith("actuated_joints:", "actuated_joints: [abs_y, abs_x, abs_z, bust_y, bust_x, r_shoulder_y, r_shoulder_x, r_arm_z, r_elbow_y, l_shoulder_y, l_shoulder_x, l_arm_z, l_elbow_y, r_knee_y]"));
  EXPECT_NE(e.find("r_knee_y"), std::string::npos) << e;
  EXPECT_NE(e.find("double support"), std::string::npos) << e;
}

TEST_F(BadConfig, NanValueIsRejected) {
  const std::string e = errorOf(defaultWith("nominal:", "nominal: {r_elbow_y: .nan}"));
  EXPECT_NE(e.find("nominal.r_elbow_y"), std::string::npos) << e;
}

TEST_F(BadConfig, NominalOutsideLimitsIsRejected) {
  const std::string e = errorOf(defaultWith("nominal:", "nominal: {r_elbow_y: 2.0}"));
  EXPECT_NE(e.find("outside the joint limits"), std::string::npos) << e;
}

TEST_F(BadConfig, UnknownEndEffectorLink) {
  const std::string e = errorOf(defaultWith("  right: {link: r_forearm", "  right: {link: r_hand, tip: [0, 0, 0]}"));
  EXPECT_NE(e.find("end_effectors.right.link"), std::string::npos) << e;
}

TEST_F(BadConfig, NotAUrdf) {
  const std::string urdf = ::testing::TempDir() + "/broken.urdf";
  std::ofstream(urdf) << "<robot name='x'><link name='a'/><joint name='j' type='revolute'>";
  const std::string e = errorOf(write("name: x\nurdf: " + urdf + "\n"));
  EXPECT_NE(e.find("urdf"), std::string::npos) << e;
}

TEST_F(BadConfig, LimitOverrideMustBeOrdered) {
  const std::string e = errorOf(defaultWith("joint_limits:", "joint_limits: {abs_y: [0.5, -0.5]}"));
  EXPECT_NE(e.find("joint_limits.abs_y"), std::string::npos) << e;
}

// The fingerprint is what the robot is: the config with a comment, another name and the URDF by
// an absolute path is the same robot; a different nominal pose or capsule radius is not.
TEST_F(BadConfig, FingerprintIsSemantic) {
  auto base = test::defaultRobot();
  std::ifstream in(test::defaultRobotPath());
  std::string same((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  same = "# a comment\n" + same;
  const size_t name = same.find("name: poise_humanoid");
  ASSERT_NE(name, std::string::npos);
  same.replace(name, 20, "name: renamed_copy  ");
  const size_t urdf = same.find("urdf: poise_humanoid.urdf");
  ASSERT_NE(urdf, std::string::npos);
  same.replace(urdf, 25, "urdf: " + std::string(POISE_MODELS_DIR) + "/poise_humanoid.urdf");
  auto copy = loadRobotModel(write(same));
  ASSERT_TRUE(copy.ok()) << copy.status().message();
  EXPECT_EQ((*copy)->fingerprint, base->fingerprint);
  EXPECT_NE((*copy)->legacy_fingerprint, base->legacy_fingerprint);  // the text did change
  auto moved = loadRobotModel(defaultWith("nominal:", "nominal: {r_elbow_y: -0.5}"));
  ASSERT_TRUE(moved.ok()) << moved.status().message();
  EXPECT_NE((*moved)->fingerprint, base->fingerprint);
  EXPECT_EQ(fingerprintHex(0xabcull), "0x0000000000000abc");
}

TEST(RobotModel, FingerprintDependsOnTheConfig) {
  auto a = defaultRobot();
  ASSERT_TRUE(a);
  auto b = loadRobotModel(test::defaultRobotPath());
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(a->fingerprint, (*b)->fingerprint);
  if (test::havePoppy()) {
    EXPECT_NE(a->fingerprint, test::poppyRobot()->fingerprint);
  }
}

}  // namespace
}  // namespace poise
