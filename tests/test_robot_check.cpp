// `poise robot check` (common/robot_check.h): the shipped robots are clean, and each silent
// misconfiguration, planted on purpose in a copy of the default robot's config or URDF, is caught
// and named by its field: a sole whose up points down, a raised or tilted second sole, an
// unstable nominal pose, capsules that always overlap (all of them reported, not the first), a
// mimic or continuous joint among the actuated ones, an inertia 1000x too large, one placeholder
// range on every actuated joint.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

#include "child_process.h"
#include "common/robot_check.h"
#include "test_support.h"

namespace poise {
namespace {

namespace fs = std::filesystem;

// A copy of the default robot (YAML and URDF) in a temporary folder, edited by plain text
// replacement; each edit must apply exactly where it is meant to (checked).
class BrokenRobot : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("poise_robot_check_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    yaml_ = test::slurp(test::defaultRobotPath());
    urdf_ = test::slurp(std::string(POISE_MODELS_DIR) + "/poise_humanoid.urdf");
  }
  void TearDown() override { fs::remove_all(dir_); }
  static void replace(std::string* text, const std::string& from, const std::string& to) {
    const size_t at = text->find(from);
    ASSERT_NE(at, std::string::npos) << "not in the file: " << from;
    text->replace(at, from.size(), to);
  }
  std::vector<RobotProblem> check() {
    std::ofstream(dir_ / "poise_humanoid.urdf") << urdf_;
    std::ofstream(dir_ / "robot.yaml") << yaml_;
    RobotLoadOptions load;
    load.allow_static_overlaps = true;
    auto model = loadRobotModel((dir_ / "robot.yaml").string(), load);
    EXPECT_TRUE(model.ok()) << model.status().message();
    if (!model.ok()) return {};
    RobotCheckOptions options;
    options.samples = 300;
    return checkRobot(**model, options);
  }
  static bool has(const std::vector<RobotProblem>& problems, const std::string& check, const std::string& field,
                  const std::string& in_message = "") {
    for (const RobotProblem& p : problems)
      if (p.check == check && p.field == field && p.message.find(in_message) != std::string::npos && !p.suggestion.empty()) return true;
    return false;
  }
  static std::string dump(const std::vector<RobotProblem>& problems) {
    std::string s;
    for (const RobotProblem& p : problems) s += "[" + p.check + "] " + p.field + ": " + p.message + " -> " + p.suggestion + "\n";
    return s;
  }
  fs::path dir_;
  std::string yaml_, urdf_;
};

TEST(RobotCheck, ShippedRobotsAreClean) {
  RobotCheckOptions options;
  options.samples = 500;
  EXPECT_TRUE(checkRobot(*test::defaultRobot(), options).empty());
  if (test::havePoppy()) EXPECT_TRUE(checkRobot(*test::poppyRobot(), options).empty());
  // Outside robots (docs/robots.md), their configs made with init + check: 6 actuated joints and
  // no waist; 17 with a 3-DoF waist.
  RobotLoadOptions load;
  load.allow_static_overlaps = true;
  for (const auto& [config, actuated] : {std::pair<std::string, int>{"robotis_op3/robotis_op3.yaml", 6}, {"unitree_g1/unitree_g1.yaml", 17}}) {
    auto robot = loadRobotModel(std::string(POISE_MODELS_DIR) + "/robots/" + config, load);
    ASSERT_TRUE(robot.ok()) << robot.status().message();
    EXPECT_EQ((*robot)->numActuated(), actuated) << config;
    const auto problems = checkRobot(**robot, options);
    EXPECT_TRUE(problems.empty()) << config << ": " << problems.size() << " problems, the first: " << (problems.empty() ? "" : problems[0].message);
  }
}

TEST_F(BrokenRobot, UnchangedCopyIsClean) {
  const auto problems = check();
  EXPECT_TRUE(problems.empty()) << dump(problems);
}

TEST_F(BrokenRobot, BaseSoleUpsideDown) {
  replace(&yaml_, "right: {link: r_foot, sole_center: [0.015, 0, -0.04], forward: [1, 0, 0], up: [0, 0, 1]",
          "right: {link: r_foot, sole_center: [0.015, 0, -0.04], forward: [1, 0, 0], up: [0, 0, -1]");
  const auto problems = check();
  EXPECT_TRUE(has(problems, "feet.up", "feet.right.up", "above the base sole's plane")) << dump(problems);
}

TEST_F(BrokenRobot, SecondSoleRaisedOrTilted) {
  replace(&yaml_, "left:  {link: l_foot, sole_center: [0.015, 0, -0.04], forward: [1, 0, 0], up: [0, 0, 1]",
          "left:  {link: l_foot, sole_center: [0.015, 0, 0.01], forward: [1, 0, 0], up: [0, 0.2, 0.98]");
  const auto problems = check();
  EXPECT_TRUE(has(problems, "feet.coplanar", "feet.left.sole_center", "0.05")) << dump(problems);
  EXPECT_TRUE(has(problems, "feet.coplanar", "feet.left.up", "tilted")) << dump(problems);
}

TEST_F(BrokenRobot, NominalPoseOutsideTheSupportPolygon) {
  // Both soles 25 cm behind the feet: the robot's CoM hangs in front of its support.
  replace(&yaml_, "right: {link: r_foot, sole_center: [0.015, 0, -0.04]", "right: {link: r_foot, sole_center: [-0.25, 0, -0.04]");
  replace(&yaml_, "left:  {link: l_foot, sole_center: [0.015, 0, -0.04]", "left:  {link: l_foot, sole_center: [-0.25, 0, -0.04]");
  const auto problems = check();
  EXPECT_TRUE(has(problems, "stability.nominal", "nominal", "outside the support polygon")) << dump(problems);
}

TEST_F(BrokenRobot, EveryAlwaysOverlappingPairIsReported) {
  // Two fat capsules on the head and the pelvis reach everything between them.
  replace(&yaml_, "  capsules:", "  capsules:\n    - {link: head, a: [0, 0, 0], b: [0, 0, 0.01], radius: 0.3}\n"
                                 "    - {link: pelvis, a: [0, 0, 0], b: [0, 0, 0.01], radius: 0.3}");
  const auto problems = check();
  int always = 0;
  for (const RobotProblem& p : problems) always += p.check == "collision.always";
  EXPECT_GE(always, 3) << dump(problems);
  EXPECT_TRUE(has(problems, "collision.always", "collision.ignore_pairs", "capsules on 'pelvis' and 'head'") ||
              has(problems, "collision.always", "collision.ignore_pairs", "capsules on 'head' and 'pelvis'"))
      << dump(problems);
}

TEST_F(BrokenRobot, MimicAndContinuousActuatedJoints) {
  replace(&urdf_, "<joint name=\"l_elbow_y\" type=\"revolute\">", "<joint name=\"l_elbow_y\" type=\"revolute\"><mimic joint=\"r_elbow_y\"/>");
  replace(&urdf_, "<joint name=\"r_elbow_y\" type=\"revolute\">", "<joint name=\"r_elbow_y\" type=\"continuous\">");
  const auto problems = check();
  EXPECT_TRUE(has(problems, "actuated", "joint_limits.r_elbow_y", "continuous")) << dump(problems);
  bool mimic = false;
  for (const RobotProblem& p : problems) mimic = mimic || (p.check == "actuated" && p.message.find("'l_elbow_y' mimics 'r_elbow_y'") != std::string::npos);
  EXPECT_TRUE(mimic) << dump(problems);
}

TEST_F(BrokenRobot, InertiaAThousandTimesTooLarge) {
  replace(&urdf_, "<inertia ixx=\"0.00017604\" ixy=\"0\" ixz=\"0\" iyy=\"0.00017604\" iyz=\"0\" izz=\"1.458e-05\"/>",
          "<inertia ixx=\"0.17604\" ixy=\"0\" ixz=\"0\" iyy=\"0.17604\" iyz=\"0\" izz=\"0.01458\"/>");
  const auto problems = check();
  EXPECT_TRUE(has(problems, "inertia", "urdf: link 'r_forearm' <inertial><inertia>", "x what")) << dump(problems);
  for (const RobotProblem& p : problems)
    if (p.check == "inertia") EXPECT_NE(p.field.find("'r_forearm'"), std::string::npos) << "only the edited link: " << dump(problems);
}

TEST_F(BrokenRobot, OnePlaceholderRangeOnEveryActuatedJoint) {
  // A URDF written with one range for every joint (the OP3's: +-2.8274 rad), here via overrides.
  std::string limits = "joint_limits: {";
  const RobotModel& m = *test::defaultRobot();
  for (int a = 0; a < m.numActuated(); ++a) limits += (a ? ", " : "") + m.joints[m.actuated[a]].name + ": [-2.8274, 2.8274]";
  replace(&yaml_, "joint_limits: {}", limits + "}");
  const auto problems = check();
  EXPECT_TRUE(has(problems, "limits.placeholder", "joint_limits", "all 13 actuated joints share the range")) << dump(problems);
  // One joint with its own range is no placeholder pattern.
  replace(&yaml_, "abs_y: [-2.8274, 2.8274]", "abs_y: [-0.5, 0.5]");
  EXPECT_FALSE(has(check(), "limits.placeholder", "joint_limits"));
}

}  // namespace
}  // namespace poise
