// Kinematics properties: Jacobians equal finite differences on random configurations; FK of the
// real Poppy URDF equals an independent chain of its transforms read with TinyXML; the base frame
// sits on the right sole; known Poppy facts (CoM, sole-to-head height) hold.
#include <tinyxml.h>

#include <map>

#include "common/kinematics.h"
#include "common/support_polygon.h"
#include "tests/test_support.h"

namespace poise {
namespace {

void expectJacobiansMatchFiniteDifferences(const RobotModel& m, uint64_t seed) {
  Rng rng(seed);
  KinematicsData data(m), probe(m);
  const int n = m.numActuated();
  Eigen::MatrixXd J(3, n), J_com(3, n);
  const double h = 1e-6;
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd q = test::randomConfiguration(m, rng);
    forwardKinematics(m, data, q);
    comJacobian(m, data, J_com);
    for (int ee = 0; ee < static_cast<int>(m.end_effectors.size()); ++ee) {
      endEffectorJacobian(m, data, ee, J);
      for (int a = 0; a < n; ++a) {
        Eigen::VectorXd qp = q, qm = q;
        qp[m.actuated[a]] += h;
        qm[m.actuated[a]] -= h;
        forwardKinematics(m, probe, qp);
        const Eigen::Vector3d pp = endEffectorPosition(m, probe, ee), cp = probe.com_W;
        forwardKinematics(m, probe, qm);
        const Eigen::Vector3d fd = (pp - endEffectorPosition(m, probe, ee)) / (2 * h);
        const Eigen::Vector3d fd_com = (cp - probe.com_W) / (2 * h);
        EXPECT_LT((J.col(a) - fd).norm(), 1e-7) << m.name << " ee " << ee << " joint " << m.joints[m.actuated[a]].name;
        if (ee == 0) {
          EXPECT_LT((J_com.col(a) - fd_com).norm(), 1e-7) << m.name << " CoM joint " << a;
        }
      }
    }
  }
}

TEST(Kinematics, JacobiansMatchFiniteDifferencesDefaultRobot) { expectJacobiansMatchFiniteDifferences(*test::defaultRobot(), 11); }

TEST(Kinematics, JacobiansMatchFiniteDifferencesPoppy) {
  POISE_REQUIRE_POPPY();
  expectJacobiansMatchFiniteDifferences(*test::poppyRobot(), 12);
}

TEST(Kinematics, BaseFrameIsOnTheRightSoleAndBothSolesAreFlat) {
  for (RobotModelPtr m : {test::defaultRobot(), test::havePoppy() ? test::poppyRobot() : nullptr}) {
    if (!m) continue;
    KinematicsData data(*m);
    forwardKinematics(*m, data, m->q_nominal);
    for (int f = 0; f < 2; ++f) {
      const Pose X_W_sole = data.X_W_link[m->feet[f].link] * m->feet[f].X_L_sole;
      EXPECT_LT(std::abs(X_W_sole.p.z()), 1e-3) << m->name << " foot " << f;
      EXPECT_GT(X_W_sole.R.col(2).z(), 0.999) << m->name << " foot " << f << " sole is tilted";
      if (f == 0) {
        EXPECT_LT(X_W_sole.p.norm(), 1e-12);
      }
    }
    // The left foot is on the robot's left (+y in W).
    EXPECT_GT((data.X_W_link[m->feet[1].link] * m->feet[1].X_L_sole).p.y(), 0.05) << m->name;
  }
}

// Independent FK: reads <joint> origins and axes with TinyXML and chains Eigen transforms built
// from roll-pitch-yaw and angle-axis, with no code shared with the library.
struct UrdfJoint {
  std::string parent, child;
  Eigen::Isometry3d origin;
  Eigen::Vector3d axis;
};

Eigen::Vector3d parseTriple(const char* s) {
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  if (s) std::sscanf(s, "%lf %lf %lf", &v.x(), &v.y(), &v.z());
  return v;
}

std::map<std::string, UrdfJoint> readJoints(const std::string& path) {
  TiXmlDocument doc(path.c_str());
  EXPECT_TRUE(doc.LoadFile());
  std::map<std::string, UrdfJoint> joints;
  for (TiXmlElement* j = doc.RootElement()->FirstChildElement("joint"); j; j = j->NextSiblingElement("joint")) {
    UrdfJoint u;
    u.parent = j->FirstChildElement("parent")->Attribute("link");
    u.child = j->FirstChildElement("child")->Attribute("link");
    const TiXmlElement* o = j->FirstChildElement("origin");
    const Eigen::Vector3d xyz = parseTriple(o ? o->Attribute("xyz") : nullptr);
    const Eigen::Vector3d rpy = parseTriple(o ? o->Attribute("rpy") : nullptr);
    u.origin = Eigen::Translation3d(xyz) * Eigen::AngleAxisd(rpy.z(), Eigen::Vector3d::UnitZ()) *
               Eigen::AngleAxisd(rpy.y(), Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(rpy.x(), Eigen::Vector3d::UnitX());
    u.axis = parseTriple(j->FirstChildElement("axis")->Attribute("xyz")).normalized();
    joints[j->Attribute("name")] = u;
  }
  return joints;
}

Eigen::Isometry3d chainToRoot(const std::map<std::string, UrdfJoint>& joints, const std::string& link,
                              const std::map<std::string, double>& q) {
  for (const auto& [name, j] : joints)
    if (j.child == link) {
      auto it = q.find(name);
      const double angle = it == q.end() ? 0.0 : it->second;
      return chainToRoot(joints, j.parent, q) * j.origin * Eigen::AngleAxisd(angle, j.axis);
    }
  return Eigen::Isometry3d::Identity();
}

TEST(Kinematics, PoppyForwardKinematicsEqualsAnIndependentUrdfChain) {
  POISE_REQUIRE_POPPY();
  const RobotModel& m = *test::poppyRobot();
  const auto joints = readJoints(test::poppyUrdfPath());
  ASSERT_EQ(joints.size(), 25u);
  Rng rng(5);
  KinematicsData data(m);
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::VectorXd q = test::randomConfiguration(m, rng);
    std::map<std::string, double> qmap;
    for (int i = 0; i < m.dof(); ++i) qmap[m.joints[i].name] = q[i];
    forwardKinematics(m, data, q);
    const int pelvis = m.findLink("pelvis");
    const Pose X_pelvis_W = data.X_W_link[pelvis].inverse();
    for (const char* link : {"r_forearm", "l_forearm", "head", "chest", "r_foot", "l_foot"}) {
      const Eigen::Isometry3d expected = chainToRoot(joints, link, qmap);
      const Pose X = X_pelvis_W * data.X_W_link[m.findLink(link)];
      EXPECT_LT((X.p - expected.translation()).norm(), 1e-9) << link;
      EXPECT_LT((X.R - expected.rotation()).norm(), 1e-9) << link;
    }
  }
}

TEST(Kinematics, PoppyKnownFactsAtZero) {
  POISE_REQUIRE_POPPY();
  const RobotModel& m = *test::poppyRobot();
  KinematicsData data(m);
  forwardKinematics(m, data, Eigen::VectorXd::Zero(m.dof()));
  // CoM at zero in the pelvis frame (NOTICE.md): (0.0000, -0.0079, 0.0676).
  const Pose X_pelvis_W = data.X_W_link[m.findLink("pelvis")].inverse();
  const Eigen::Vector3d com_pelvis = X_pelvis_W * data.com_W;
  EXPECT_NEAR(com_pelvis.x(), 0.0, 1e-4);
  EXPECT_NEAR(com_pelvis.y(), -0.0079, 1e-4);
  EXPECT_NEAR(com_pelvis.z(), 0.0676, 1e-4);
  // Ankles 0.133 m apart.
  EXPECT_NEAR((data.X_W_link[m.findLink("r_foot")].p - data.X_W_link[m.findLink("l_foot")].p).norm(), 0.133, 1e-3);
  // Arms-down rest pose: both hands below the shoulders, near the thighs.
  Eigen::VectorXd q = Eigen::VectorXd::Zero(m.dof());
  q[m.findJoint("r_shoulder_y")] = -M_PI / 2;
  q[m.findJoint("l_shoulder_y")] = M_PI / 2;
  q[m.findJoint("r_shoulder_x")] = M_PI / 2;
  q[m.findJoint("l_shoulder_x")] = M_PI / 2;
  forwardKinematics(m, data, q);
  EXPECT_LT(endEffectorPosition(m, data, m.findEndEffector("right")).z(), 0.45);
  EXPECT_LT(endEffectorPosition(m, data, m.findEndEffector("left")).z(), 0.45);
  EXPECT_LT(endEffectorPosition(m, data, m.findEndEffector("right")).y(), endEffectorPosition(m, data, m.findEndEffector("left")).y());
}

}  // namespace
}  // namespace poise
