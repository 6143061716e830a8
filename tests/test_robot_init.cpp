// `poise robot init` (common/robot_init.h): from the default robot's URDF alone it finds what its
// hand-written config says (the 13 actuated joints in order, both soles from the collision boxes,
// the hands and their tips); from Poppy's URDF (frames: +x left, +y back) the same joints and the
// soles' forward and up; the drafts load; a URDF without two legs is an error saying so.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "child_process.h"
#include "common/robot_check.h"
#include "common/robot_init.h"
#include "test_support.h"

namespace poise {
namespace {

namespace fs = std::filesystem;

RobotModelPtr loadDraft(const std::string& urdf, const std::string& tag) {
  RobotInitOptions o;
  o.urdf_path = urdf;
  o.urdf_in_config = urdf;
  auto draft = draftRobotConfig(o);
  EXPECT_TRUE(draft.ok()) << draft.status().message();
  if (!draft.ok()) return nullptr;
  const std::string path = ::testing::TempDir() + "/draft_" + tag + "_" + std::to_string(::getpid()) + ".yaml";
  std::ofstream(path) << *draft;
  RobotLoadOptions load;
  load.allow_static_overlaps = true;
  auto m = loadRobotModel(path, load);
  EXPECT_TRUE(m.ok()) << m.status().message() << "\n" << *draft;
  fs::remove(path);
  return m.ok() ? *m : nullptr;
}

void expectSameRobotParts(const RobotModel& draft, const RobotModel& shipped, bool same_soles) {
  ASSERT_EQ(draft.numActuated(), shipped.numActuated());
  for (int a = 0; a < shipped.numActuated(); ++a) EXPECT_EQ(draft.joints[draft.actuated[a]].name, shipped.joints[shipped.actuated[a]].name) << a;
  for (const std::string side : {"right", "left"}) {
    const int de = draft.findEndEffector(side), se = shipped.findEndEffector(side);
    ASSERT_GE(de, 0);
    EXPECT_EQ(draft.links[draft.end_effectors[de].link].name, shipped.links[shipped.end_effectors[se].link].name) << side;
  }
  ASSERT_EQ(draft.feet.size(), 2u);
  for (size_t f = 0; f < 2; ++f) {
    EXPECT_EQ(draft.feet[f].name, shipped.feet[f].name);
    EXPECT_EQ(draft.links[draft.feet[f].link].name, shipped.links[shipped.feet[f].link].name);
    EXPECT_TRUE(draft.feet[f].X_L_sole.R.isApprox(shipped.feet[f].X_L_sole.R, 1e-6)) << "forward / up of " << draft.feet[f].name;
    if (!same_soles) continue;
    EXPECT_TRUE(draft.feet[f].X_L_sole.p.isApprox(shipped.feet[f].X_L_sole.p, 1e-6)) << draft.feet[f].X_L_sole.p.transpose();
    EXPECT_NEAR(draft.feet[f].length, shipped.feet[f].length, 1e-9);
    EXPECT_NEAR(draft.feet[f].width, shipped.feet[f].width, 1e-9);
  }
}

TEST(RobotInit, DefaultRobotFromItsUrdfAlone) {
  auto draft = loadDraft(std::string(POISE_MODELS_DIR) + "/poise_humanoid.urdf", "default");
  ASSERT_TRUE(draft);
  expectSameRobotParts(*draft, *test::defaultRobot(), /*same_soles=*/true);
  EXPECT_TRUE(draft->end_effectors[0].p_L_tip.isApprox(test::defaultRobot()->end_effectors[0].p_L_tip, 1e-6));
  // Besides the pairs that overlap everywhere (the CLI adds those to ignore_pairs), clean.
  for (const RobotProblem& p : checkRobot(*draft, RobotCheckOptions{300, 1}))
    EXPECT_EQ(p.check, "collision.always") << p.field << ": " << p.message;
}

TEST(RobotInit, PoppyWithItsOwnAxes) {
  if (!test::havePoppy()) FAIL() << "no Poppy URDF at " << test::poppyUrdfPath();
  auto draft = loadDraft(test::poppyUrdfPath(), "poppy");
  ASSERT_TRUE(draft);
  expectSameRobotParts(*draft, *test::poppyRobot(), /*same_soles=*/false);  // its URDF has no collision primitives
}

// The outside robots' URDFs have no collision primitives on the feet: the soles come from the foot
// links' inertia boxes. The G1's shipped config is init's draft unedited (same semantic
// fingerprint); the OP3's draft differs from its shipped config only where the config says it was
// edited: check flags its placeholder joint ranges, and its inertia soles lie within 1.5 cm of the
// published sole. Heavy links off the limbs (the heads) get a capsule.
TEST(RobotInit, OutsideRobotsDraftsAgainstTheirShippedConfigs) {
  const std::string dir = std::string(POISE_MODELS_DIR) + "/robots/";
  RobotLoadOptions load;
  load.allow_static_overlaps = true;
  auto g1 = loadRobotModel(dir + "unitree_g1/unitree_g1.yaml", load);
  ASSERT_TRUE(g1.ok()) << g1.status().message();
  auto g1_draft = loadDraft(dir + "unitree_g1/unitree_g1.urdf", "g1");
  ASSERT_TRUE(g1_draft);
  EXPECT_EQ(g1_draft->fingerprint, (*g1)->fingerprint) << "the shipped G1 config is init's draft";

  auto op3 = loadRobotModel(dir + "robotis_op3/robotis_op3.yaml", load);
  ASSERT_TRUE(op3.ok()) << op3.status().message();
  auto op3_draft = loadDraft(dir + "robotis_op3/robotis_op3.urdf", "op3");
  ASSERT_TRUE(op3_draft);
  expectSameRobotParts(*op3_draft, **op3, /*same_soles=*/false);
  for (size_t f = 0; f < 2; ++f) {
    EXPECT_LT((op3_draft->feet[f].X_L_sole.p - (*op3)->feet[f].X_L_sole.p).norm(), 0.015) << op3_draft->feet[f].X_L_sole.p.transpose();
    EXPECT_NEAR(op3_draft->feet[f].length, (*op3)->feet[f].length, 0.01);
    EXPECT_NEAR(op3_draft->feet[f].width, (*op3)->feet[f].width, 0.02);
  }
  bool placeholder = false, head = false;
  for (const RobotProblem& p : checkRobot(*op3_draft, RobotCheckOptions{300, 1})) placeholder = placeholder || p.check == "limits.placeholder";
  EXPECT_TRUE(placeholder);
  for (const Capsule& c : op3_draft->capsules) head = head || op3_draft->links[c.link].name == "head_tilt_link";
  EXPECT_TRUE(head);
}

TEST(RobotInit, WithoutTwoLegsItSaysSo) {
  const std::string path = ::testing::TempDir() + "/one_arm_" + std::to_string(::getpid()) + ".urdf";
  std::ofstream(path) << R"(<robot name="arm"><link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
    <link name="a"/><joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>)";
  RobotInitOptions o;
  o.urdf_path = o.urdf_in_config = path;
  auto draft = draftRobotConfig(o);
  ASSERT_FALSE(draft.ok());
  EXPECT_NE(draft.status().message().find("no two legs"), std::string::npos) << draft.status().message();
  fs::remove(path);
}

}  // namespace
}  // namespace poise
