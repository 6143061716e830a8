#include "common/robot_model.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <urdf_parser/urdf_parser.h>

#include "common/atomic_file.h"
#include "common/urdf_pose.h"
#include "common/kinematics.h"
#include "common/self_collision.h"

#ifndef POISE_MODELS_DIR_DEFAULT
#define POISE_MODELS_DIR_DEFAULT "models"
#endif

namespace poise {
namespace {

namespace fs = std::filesystem;

// FNV-1a-style 64-bit hash of the files' text: the legacy fingerprint (policies made before the
// semantic one carry it; `poise policy migrate` rewrites them). Its offset basis
// (1469598103934665603) is a digit short of the standard FNV one, as those policies need.
uint64_t fnv1a(const std::string& s, uint64_t h = 1469598103934665603ull) { return fnv1a64(s.data(), s.size(), h); }

// What the robot is, not how its files are written: every value the model was built from (links,
// joints, masses, inertias, limits, the action's joints and order, the poses, hands, soles,
// capsules and the pairs checked), lengths and angles to 1e-9. Comments, formatting, the robot's
// name and file paths do not count.
class ValueHash {
 public:
  void add(const std::string& s) {
    add(static_cast<int64_t>(s.size()));
    h_ = fnv1a64(s.data(), s.size(), h_);
  }
  void add(int64_t v) { h_ = fnv1a64(&v, sizeof v, h_); }
  void add(double v) { add(static_cast<int64_t>(std::llround(v * 1e9))); }
  template <typename Derived>
  void add(const Eigen::MatrixBase<Derived>& m) {
    for (int i = 0; i < m.rows(); ++i)
      for (int j = 0; j < m.cols(); ++j) add(static_cast<double>(m(i, j)));
  }
  void add(const Pose& X) { add(X.R), add(X.p); }
  uint64_t value() const { return h_; }

 private:
  uint64_t h_ = fnv1a64("poise robot v1", 14);
};

uint64_t semanticFingerprint(const RobotModel& m) {
  ValueHash h;
  for (const Link& l : m.links) {
    h.add(l.name), h.add(int64_t{l.parent}), h.add(l.joint_name), h.add(static_cast<int64_t>(l.joint_type)), h.add(int64_t{l.q_index});
    h.add(l.X_parent_joint), h.add(l.axis_J), h.add(l.mass), h.add(l.com_L), h.add(l.inertia_L);
  }
  for (const JointInfo& j : m.joints) h.add(j.name), h.add(j.lower), h.add(j.upper), h.add(j.velocity_limit), h.add(j.mimic_of);
  for (int q : m.actuated) h.add(int64_t{q});
  h.add(m.q_nominal);
  for (const EndEffector& e : m.end_effectors) h.add(e.name), h.add(int64_t{e.link}), h.add(e.p_L_tip);
  for (const Foot& f : m.feet) h.add(f.name), h.add(int64_t{f.link}), h.add(f.X_L_sole), h.add(f.length), h.add(f.width);
  for (const Capsule& c : m.capsules) h.add(int64_t{c.link}), h.add(c.a_L), h.add(c.b_L), h.add(c.radius);
  for (const auto& [a, b] : m.collision_pairs) h.add(int64_t{a}), h.add(int64_t{b});
  return h.value();
}

// Field readers: every error names the dotted field path.
Status readDouble(const YAML::Node& n, const std::string& field, double* out) {
  if (!n || !n.IsScalar()) return invalidArgument(field + ": expected a number");
  try {
    *out = n.as<double>();
  } catch (const YAML::Exception&) {
    return invalidArgument(field + ": expected a number, got '" + n.Scalar() + "'");
  }
  if (!std::isfinite(*out)) return invalidArgument(field + ": must be finite, got '" + n.Scalar() + "'");
  return Status::Ok();
}

Status readVec3(const YAML::Node& n, const std::string& field, Eigen::Vector3d* out) {
  if (!n || !n.IsSequence() || n.size() != 3) return invalidArgument(field + ": expected [x, y, z]");
  for (int i = 0; i < 3; ++i) POISE_RETURN_IF_ERROR(readDouble(n[i], field + "[" + std::to_string(i) + "]", &(*out)[i]));
  return Status::Ok();
}

Status readString(const YAML::Node& n, const std::string& field, std::string* out) {
  if (!n || !n.IsScalar()) return invalidArgument(field + ": expected a string");
  *out = n.Scalar();
  return Status::Ok();
}

class Loader {
 public:
  Loader(std::string path, RobotLoadOptions options) : path_(std::move(path)), options_(options) {}

  Result<RobotModelPtr> load() {
    auto text = readWholeFile(path_);
    if (!text.ok()) return text.status();
    YAML::Node root;
    try {
      root = YAML::Load(*text);
    } catch (const YAML::Exception& e) {
      return invalidArgument(path_ + ": YAML parse error at line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
    }
    if (!root.IsMap()) return invalidArgument(path_ + ": expected a mapping at the top level");
    Status st = build(root, *text);
    if (!st.ok()) return st.withContext(path_);
    return RobotModelPtr(std::move(model_));
  }

 private:
  Status build(const YAML::Node& root, const std::string& yaml_text) {
    model_ = std::make_shared<RobotModel>();
    RobotModel& m = *model_;
    m.config_path = path_;
    POISE_RETURN_IF_ERROR(readString(root["name"], "name", &m.name));
    std::string urdf_rel;
    POISE_RETURN_IF_ERROR(readString(root["urdf"], "urdf", &urdf_rel));
    fs::path urdf_path = urdf_rel;
    if (urdf_path.is_relative()) urdf_path = fs::path(path_).parent_path() / urdf_path;
    m.urdf_path = urdf_path.string();
    auto urdf_text = readWholeFile(m.urdf_path);
    if (!urdf_text.ok()) return invalidArgument("urdf: " + urdf_text.status().message());
    urdf::ModelInterfaceSharedPtr urdf_model = urdf::parseURDF(*urdf_text);
    if (!urdf_model) return invalidArgument("urdf: " + m.urdf_path + ": not a valid URDF (urdfdom rejected it)");
    m.legacy_fingerprint = fnv1a(*urdf_text, fnv1a(yaml_text));

    POISE_RETURN_IF_ERROR(buildTree(*urdf_model));
    POISE_RETURN_IF_ERROR(readLimits(root["joint_limits"]));
    POISE_RETURN_IF_ERROR(readActuated(root["actuated_joints"]));
    m.q_nominal = Eigen::VectorXd::Zero(m.dof());
    POISE_RETURN_IF_ERROR(readJointValues(root["stance"], "stance", /*actuated=*/false));
    POISE_RETURN_IF_ERROR(readJointValues(root["nominal"], "nominal", /*actuated=*/true));
    // Unlisted joints stay at 0, which must then lie within their limits.
    for (int q = 0; q < m.dof(); ++q)
      if (m.q_nominal[q] < m.joints[q].lower || m.q_nominal[q] > m.joints[q].upper) {
        const bool act = std::find(m.actuated.begin(), m.actuated.end(), q) != m.actuated.end();
        return invalidArgument(std::string(act ? "nominal." : "stance.") + m.joints[q].name +
                               ": unlisted, and its default 0 lies outside the joint limits; give a value");
      }
    POISE_RETURN_IF_ERROR(readEndEffectors(root["end_effectors"]));
    POISE_RETURN_IF_ERROR(readFeet(root["feet"], root["base_foot"]));
    computeMovedBy();
    POISE_RETURN_IF_ERROR(checkFeetNotActuated());
    POISE_RETURN_IF_ERROR(readCollision(root["collision"]));
    for (const Link& l : m.links) m.total_mass += l.mass;
    if (!(m.total_mass > 0.0)) return invalidArgument("urdf: total mass from <inertial> tags must be positive");
    m.fingerprint = semanticFingerprint(m);
    return options_.allow_static_overlaps ? Status::Ok() : checkStaticPairs();
  }

  Status buildTree(const urdf::ModelInterface& u) {
    RobotModel& m = *model_;
    urdf::LinkConstSharedPtr root = u.getRoot();
    if (!root) return invalidArgument("urdf: no root link");
    // Depth-first, children in URDF order, so parents precede children.
    std::vector<std::pair<urdf::LinkConstSharedPtr, int>> stack{{root, -1}};
    while (!stack.empty()) {
      auto [ul, parent] = stack.back();
      stack.pop_back();
      Link link;
      link.name = ul->name;
      link.parent = parent;
      if (ul->inertial) {
        link.mass = ul->inertial->mass;
        Pose X_L_inertial = toPose(ul->inertial->origin);
        link.com_L = X_L_inertial.p;
        const auto& in = *ul->inertial;
        Eigen::Matrix3d I;
        I << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
        link.inertia_L = X_L_inertial.R * I * X_L_inertial.R.transpose();
        if (!(link.mass >= 0.0) || !std::isfinite(link.mass))
          return invalidArgument("urdf: link '" + link.name + "': <inertial><mass> must be finite and >= 0");
      }
      if (const auto& uj = ul->parent_joint) {
        link.joint_name = uj->name;
        link.X_parent_joint = toPose(uj->parent_to_joint_origin_transform);
        switch (uj->type) {
          case urdf::Joint::REVOLUTE: link.joint_type = JointType::kRevolute; break;
          case urdf::Joint::CONTINUOUS: link.joint_type = JointType::kContinuous; break;
          case urdf::Joint::PRISMATIC: link.joint_type = JointType::kPrismatic; break;
          case urdf::Joint::FIXED: link.joint_type = JointType::kFixed; break;
          default: return invalidArgument("urdf: joint '" + uj->name + "': type not supported (floating/planar)");
        }
        if (link.joint_type != JointType::kFixed) {
          Eigen::Vector3d axis(uj->axis.x, uj->axis.y, uj->axis.z);
          if (!(axis.norm() > 1e-9)) return invalidArgument("urdf: joint '" + uj->name + "': zero axis");
          link.axis_J = axis.normalized();
          JointInfo j;
          j.name = uj->name;
          if (uj->mimic) j.mimic_of = uj->mimic->joint_name;
          j.link = static_cast<int>(m.links.size());
          if (link.joint_type == JointType::kContinuous) {
            j.lower = -M_PI;
            j.upper = M_PI;
          } else if (uj->limits) {
            j.lower = uj->limits->lower;
            j.upper = uj->limits->upper;
            j.velocity_limit = uj->limits->velocity;
          } else {
            return invalidArgument("urdf: joint '" + uj->name + "': revolute joint without <limit>");
          }
          link.q_index = m.dof();
          m.joints.push_back(j);
        }
      }
      const int index = static_cast<int>(m.links.size());
      m.links.push_back(std::move(link));
      for (auto it = ul->child_links.rbegin(); it != ul->child_links.rend(); ++it) stack.push_back({*it, index});
    }
    return Status::Ok();
  }

  Status jointByName(const std::string& name, const std::string& field, int* q) const {
    *q = model_->findJoint(name);
    if (*q < 0) return invalidArgument(field + ": no movable joint '" + name + "' in the URDF");
    return Status::Ok();
  }

  Status readLimits(const YAML::Node& n) {
    if (!n) return Status::Ok();
    if (!n.IsMap()) return invalidArgument("joint_limits: expected a mapping joint -> [lower, upper]");
    for (const auto& kv : n) {
      const std::string name = kv.first.Scalar();
      const std::string field = "joint_limits." + name;
      int q;
      POISE_RETURN_IF_ERROR(jointByName(name, field, &q));
      if (!kv.second.IsSequence() || kv.second.size() != 2) return invalidArgument(field + ": expected [lower, upper]");
      double lo, hi;
      POISE_RETURN_IF_ERROR(readDouble(kv.second[0], field + "[0]", &lo));
      POISE_RETURN_IF_ERROR(readDouble(kv.second[1], field + "[1]", &hi));
      if (!(lo < hi)) return invalidArgument(field + ": lower must be < upper");
      model_->joints[q].lower = lo;
      model_->joints[q].upper = hi;
    }
    for (const JointInfo& j : model_->joints)
      if (!(j.lower <= j.upper)) return invalidArgument("urdf: joint '" + j.name + "': lower limit above upper (override it in joint_limits)");
    return Status::Ok();
  }

  Status readActuated(const YAML::Node& n) {
    if (!n || !n.IsSequence() || n.size() == 0) return invalidArgument("actuated_joints: expected a non-empty list of joint names");
    if (n.size() > kMaxActuated) return invalidArgument("actuated_joints: at most " + std::to_string(kMaxActuated) + " joints");
    std::set<int> seen;
    for (size_t i = 0; i < n.size(); ++i) {
      const std::string field = "actuated_joints[" + std::to_string(i) + "]";
      std::string name;
      POISE_RETURN_IF_ERROR(readString(n[i], field, &name));
      int q;
      POISE_RETURN_IF_ERROR(jointByName(name, field, &q));
      if (!seen.insert(q).second) return invalidArgument(field + ": joint '" + name + "' listed twice");
      model_->actuated.push_back(q);
    }
    return Status::Ok();
  }

  Status readJointValues(const YAML::Node& n, const std::string& key, bool actuated) {
    if (!n) return Status::Ok();
    if (!n.IsMap()) return invalidArgument(key + ": expected a mapping joint -> value");
    RobotModel& m = *model_;
    for (const auto& kv : n) {
      const std::string name = kv.first.Scalar();
      const std::string field = key + "." + name;
      int q;
      POISE_RETURN_IF_ERROR(jointByName(name, field, &q));
      const bool is_actuated = std::find(m.actuated.begin(), m.actuated.end(), q) != m.actuated.end();
      if (is_actuated != actuated)
        return invalidArgument(field + (actuated ? ": not an actuated joint (put it in stance)" : ": an actuated joint (put it in nominal)"));
      double v;
      POISE_RETURN_IF_ERROR(readDouble(kv.second, field, &v));
      if (v < m.joints[q].lower || v > m.joints[q].upper)
        return invalidArgument(field + ": " + std::to_string(v) + " outside the joint limits [" + std::to_string(m.joints[q].lower) +
                               ", " + std::to_string(m.joints[q].upper) + "]");
      m.q_nominal[q] = v;
    }
    return Status::Ok();
  }

  Status linkByName(const YAML::Node& n, const std::string& field, int* link) const {
    std::string name;
    POISE_RETURN_IF_ERROR(readString(n, field, &name));
    *link = model_->findLink(name);
    if (*link < 0) return invalidArgument(field + ": no link '" + name + "' in the URDF");
    return Status::Ok();
  }

  Status readEndEffectors(const YAML::Node& n) {
    if (!n || !n.IsMap() || n.size() == 0) return invalidArgument("end_effectors: expected a mapping name -> {link, tip}");
    for (const auto& kv : n) {
      EndEffector ee;
      ee.name = kv.first.Scalar();
      const std::string field = "end_effectors." + ee.name;
      POISE_RETURN_IF_ERROR(linkByName(kv.second["link"], field + ".link", &ee.link));
      if (kv.second["tip"]) POISE_RETURN_IF_ERROR(readVec3(kv.second["tip"], field + ".tip", &ee.p_L_tip));
      model_->end_effectors.push_back(ee);
    }
    return Status::Ok();
  }

  Status readFoot(const YAML::Node& n, const std::string& name, Foot* foot) const {
    const std::string field = "feet." + name;
    if (!n || !n.IsMap()) return invalidArgument(field + ": expected {link, sole_center, forward, up, length, width}");
    foot->name = name;
    POISE_RETURN_IF_ERROR(linkByName(n["link"], field + ".link", &foot->link));
    Eigen::Vector3d center, forward, up;
    POISE_RETURN_IF_ERROR(readVec3(n["sole_center"], field + ".sole_center", &center));
    POISE_RETURN_IF_ERROR(readVec3(n["forward"], field + ".forward", &forward));
    POISE_RETURN_IF_ERROR(readVec3(n["up"], field + ".up", &up));
    POISE_RETURN_IF_ERROR(readDouble(n["length"], field + ".length", &foot->length));
    POISE_RETURN_IF_ERROR(readDouble(n["width"], field + ".width", &foot->width));
    if (!(foot->length > 0 && foot->width > 0)) return invalidArgument(field + ": length and width must be > 0");
    if (forward.norm() < 1e-9 || up.norm() < 1e-9 || std::abs(forward.normalized().dot(up.normalized())) > 1e-6)
      return invalidArgument(field + ": forward and up must be non-zero and perpendicular");
    const Eigen::Vector3d x = forward.normalized(), z = up.normalized();
    foot->X_L_sole.R.col(0) = x;
    foot->X_L_sole.R.col(1) = z.cross(x);
    foot->X_L_sole.R.col(2) = z;
    foot->X_L_sole.p = center;
    return Status::Ok();
  }

  Status readFeet(const YAML::Node& n, const YAML::Node& base) {
    if (!n || !n.IsMap() || n.size() != 2) return invalidArgument("feet: expected exactly two feet (double support)");
    std::string base_name;
    POISE_RETURN_IF_ERROR(readString(base, "base_foot", &base_name));
    if (!n[base_name]) return invalidArgument("base_foot: '" + base_name + "' is not one of feet");
    Foot base_foot, other;
    POISE_RETURN_IF_ERROR(readFoot(n[base_name], base_name, &base_foot));
    for (const auto& kv : n)
      if (kv.first.Scalar() != base_name) POISE_RETURN_IF_ERROR(readFoot(kv.second, kv.first.Scalar(), &other));
    model_->feet = {base_foot, other};
    return Status::Ok();
  }

  void computeMovedBy() {
    RobotModel& m = *model_;
    for (size_t i = 0; i < m.links.size(); ++i) {
      Link& l = m.links[i];
      if (l.parent >= 0) l.moved_by = m.links[l.parent].moved_by;
      for (int a = 0; a < m.numActuated(); ++a)
        if (l.q_index == m.actuated[a]) l.moved_by.set(a);
    }
  }

  Status checkFeetNotActuated() const {
    const RobotModel& m = *model_;
    for (const Foot& f : m.feet)
      if (m.links[f.link].moved_by.any())
        for (int a = 0; a < m.numActuated(); ++a)
          if (m.links[f.link].moved_by.test(a))
            return invalidArgument("actuated_joints: '" + m.joints[m.actuated[a]].name + "' moves the foot '" + f.name +
                                   "'; in double support both feet stay planted, so leg joints cannot be actuated");
    return Status::Ok();
  }

  Status readCollision(const YAML::Node& n) {
    RobotModel& m = *model_;
    if (!n) return Status::Ok();
    const YAML::Node caps = n["capsules"];
    if (caps) {
      if (!caps.IsSequence()) return invalidArgument("collision.capsules: expected a list");
      for (size_t i = 0; i < caps.size(); ++i) {
        const std::string field = "collision.capsules[" + std::to_string(i) + "]";
        Capsule c;
        POISE_RETURN_IF_ERROR(linkByName(caps[i]["link"], field + ".link", &c.link));
        POISE_RETURN_IF_ERROR(readVec3(caps[i]["a"], field + ".a", &c.a_L));
        POISE_RETURN_IF_ERROR(readVec3(caps[i]["b"], field + ".b", &c.b_L));
        POISE_RETURN_IF_ERROR(readDouble(caps[i]["radius"], field + ".radius", &c.radius));
        if (!(c.radius > 0)) return invalidArgument(field + ".radius: must be > 0");
        m.capsules.push_back(c);
      }
    }
    std::set<std::pair<int, int>> ignored;
    const YAML::Node ign = n["ignore_pairs"];
    if (ign) {
      if (!ign.IsSequence()) return invalidArgument("collision.ignore_pairs: expected a list of [link, link]");
      for (size_t i = 0; i < ign.size(); ++i) {
        const std::string field = "collision.ignore_pairs[" + std::to_string(i) + "]";
        if (!ign[i].IsSequence() || ign[i].size() != 2) return invalidArgument(field + ": expected [link, link]");
        int a, b;
        POISE_RETURN_IF_ERROR(linkByName(ign[i][0], field + "[0]", &a));
        POISE_RETURN_IF_ERROR(linkByName(ign[i][1], field + "[1]", &b));
        ignored.insert({std::min(a, b), std::max(a, b)});
      }
    }
    for (int i = 0; i < static_cast<int>(m.capsules.size()); ++i)
      for (int j = i + 1; j < static_cast<int>(m.capsules.size()); ++j) {
        const int a = m.capsules[i].link, b = m.capsules[j].link;
        if (a == b || m.links[a].parent == b || m.links[b].parent == a) continue;
        if (ignored.count({std::min(a, b), std::max(a, b)})) continue;
        m.collision_pairs.push_back({i, j});
        if (m.links[a].moved_by != m.links[b].moved_by) m.dynamic_collision_pairs.push_back({i, j});
      }
    return Status::Ok();
  }

  // Pairs that no actuated joint can change are checked once here: if they touch at the stance,
  // every configuration would count as colliding.
  Status checkStaticPairs() const {
    const RobotModel& m = *model_;
    KinematicsData data(m);
    forwardKinematics(m, data, m.q_nominal);
    for (const auto& [i, j] : m.collision_pairs) {
      const int a = m.capsules[i].link, b = m.capsules[j].link;
      if (m.links[a].moved_by != m.links[b].moved_by) continue;
      const double d = capsulePairDistance(m, data, i, j);
      if (d <= 0.0)
        return invalidArgument("collision: capsules on '" + m.links[a].name + "' and '" + m.links[b].name + "' overlap (" +
                               std::to_string(d) + " m) and never move apart; add the pair to collision.ignore_pairs");
    }
    return Status::Ok();
  }

  std::string path_;
  RobotLoadOptions options_;
  std::shared_ptr<RobotModel> model_;
};

}  // namespace

int RobotModel::findLink(const std::string& n) const {
  for (size_t i = 0; i < links.size(); ++i)
    if (links[i].name == n) return static_cast<int>(i);
  return -1;
}

int RobotModel::findJoint(const std::string& n) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == n) return static_cast<int>(i);
  return -1;
}

int RobotModel::findEndEffector(const std::string& n) const {
  for (size_t i = 0; i < end_effectors.size(); ++i)
    if (end_effectors[i].name == n) return static_cast<int>(i);
  return -1;
}

Eigen::VectorXd RobotModel::fullConfiguration(const Eigen::VectorXd& q_act) const {
  POISE_DEMAND(q_act.size() == numActuated());
  Eigen::VectorXd q = q_nominal;
  for (int a = 0; a < numActuated(); ++a) q[actuated[a]] = q_act[a];
  return q;
}

Eigen::VectorXd RobotModel::actuatedConfiguration(const Eigen::VectorXd& q_full) const {
  POISE_DEMAND(q_full.size() == dof());
  Eigen::VectorXd q(numActuated());
  for (int a = 0; a < numActuated(); ++a) q[a] = q_full[actuated[a]];
  return q;
}

Eigen::VectorXd RobotModel::actuatedLower() const {
  Eigen::VectorXd v(numActuated());
  for (int a = 0; a < numActuated(); ++a) v[a] = joints[actuated[a]].lower;
  return v;
}

Eigen::VectorXd RobotModel::actuatedUpper() const {
  Eigen::VectorXd v(numActuated());
  for (int a = 0; a < numActuated(); ++a) v[a] = joints[actuated[a]].upper;
  return v;
}

Result<RobotModelPtr> loadRobotModel(const std::string& config_path, const RobotLoadOptions& options) {
  return Loader(config_path, options).load();
}

std::string modelsDir() {
  const char* env = std::getenv("POISE_MODELS_DIR");
  if (env && *env) return env;
  // An installed copy (PREFIX/bin/poise with PREFIX/share/poise/models) finds its own models; the
  // build tree falls through to the folder compiled in.
  static const std::string found = [] {
    std::error_code ec;
    const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (!ec) {
      const std::filesystem::path installed = exe.parent_path().parent_path() / "share" / "poise" / "models";
      if (std::filesystem::exists(installed / "poise_humanoid.yaml", ec)) return installed.string();
    }
    return std::string(POISE_MODELS_DIR_DEFAULT);
  }();
  return found;
}

std::string defaultRobotConfigPath() { return modelsDir() + "/poise_humanoid.yaml"; }

}  // namespace poise

namespace poise {

std::string fingerprintHex(uint64_t fingerprint) {
  char b[24];
  std::snprintf(b, sizeof b, "0x%016llx", static_cast<unsigned long long>(fingerprint));
  return b;
}

}  // namespace poise
