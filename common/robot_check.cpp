#include "common/robot_check.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/kinematics.h"
#include "common/rng.h"
#include "common/self_collision.h"
#include "common/support_polygon.h"
#include "common/zmp.h"

namespace poise {
namespace {

std::string num(double v, int digits = 4) {
  char b[48];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  std::string s = b;
  if (s == "-0." + std::string(digits, '0')) s = s.substr(1);  // no "-0.000"
  return s;
}

std::string vec3(const Eigen::Vector3d& v, int digits = 4) { return "[" + num(v.x(), digits) + ", " + num(v.y(), digits) + ", " + num(v.z(), digits) + "]"; }

double degrees(double rad) { return rad * 180.0 / M_PI; }
double angleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

void checkCollisions(const RobotModel& m, const RobotCheckOptions& o, std::vector<RobotProblem>* out) {
  const auto& pairs = m.collision_pairs;
  if (pairs.empty()) return;
  KinematicsData data(m);
  std::vector<int> overlapping(pairs.size(), 0);
  std::vector<double> dmin(pairs.size(), 1e9), dmax(pairs.size(), -1e9);
  Rng rng(o.seed);
  Eigen::VectorXd q = m.q_nominal;
  const int samples = std::max(1, o.samples);
  for (int s = 0; s < samples; ++s) {
    for (int a = 0; a < m.numActuated(); ++a) {
      const JointInfo& j = m.joints[m.actuated[a]];
      q[m.actuated[a]] = rng.uniform(j.lower, j.upper);
    }
    forwardKinematics(m, data, q);
    for (size_t k = 0; k < pairs.size(); ++k) {
      const double d = capsulePairDistance(m, data, pairs[k].first, pairs[k].second);
      overlapping[k] += d <= 0.0;
      dmin[k] = std::min(dmin[k], d);
      dmax[k] = std::max(dmax[k], d);
    }
  }
  forwardKinematics(m, data, m.q_nominal);
  for (size_t k = 0; k < pairs.size(); ++k) {
    const std::string a = m.links[m.capsules[pairs[k].first].link].name, b = m.links[m.capsules[pairs[k].second].link].name;
    const double at_nominal = capsulePairDistance(m, data, pairs[k].first, pairs[k].second);
    if (overlapping[k] == samples) {
      out->push_back({"collision.always", "collision.ignore_pairs",
                      "capsules on '" + a + "' and '" + b + "' overlap in every one of " + std::to_string(samples) +
                          " sampled configurations (surface distance " + num(dmin[k]) + " to " + num(dmax[k]) + " m)",
                      "add [" + a + ", " + b + "] to collision.ignore_pairs (neighbours across a link without a capsule), or shrink the capsules"});
    } else if (at_nominal <= 0.0) {
      out->push_back({"collision.nominal", "nominal",
                      "the nominal pose collides: capsules on '" + a + "' and '" + b + "' overlap by " + num(-at_nominal) + " m",
                      "change the nominal pose of the joints between '" + a + "' and '" + b + "' (" +
                          std::to_string(100 * overlapping[k] / samples) + "% of sampled configurations overlap)"});
    }
  }
}

void checkFeet(const RobotModel& m, std::vector<RobotProblem>* out) {
  KinematicsData data(m);
  forwardKinematics(m, data, m.q_nominal);
  const Foot& base = m.feet[0];
  const Eigen::Matrix3d R_W_baselink = data.X_W_link[base.link].R;
  const Eigen::Vector3d up_L = base.X_L_sole.R.col(2);
  if (data.com_W.z() <= 0.02) {
    out->push_back({"feet.up", "feet." + base.name + ".up",
                    "the centre of mass is " + num(data.com_W.z()) + " m above the base sole's plane: `up` points down or sideways",
                    "up: " + vec3(-up_L, 3) + " (or the axis of the foot link that points to the head)"});
  }
  // URDFs are z-up: the root's z axis is the designer's vertical. A base sole tilted from it
  // tilts the whole robot in W.
  const Eigen::Vector3d z_root_W = data.X_W_link[0].R.col(2);
  const double tilt = angleBetween(z_root_W, Eigen::Vector3d::UnitZ());
  if (data.com_W.z() > 0.02 && tilt > 5.0 * M_PI / 180.0) {
    out->push_back({"feet.tilt", "feet." + base.name + ".up",
                    "the base sole's up is " + num(degrees(tilt), 1) + " deg from the URDF root link's z axis (URDFs are z-up: is the sole tilted?)",
                    "up: " + vec3(R_W_baselink.transpose() * z_root_W, 3) + " (the root's z axis in the foot link's frame)"});
  }
  for (size_t f = 1; f < m.feet.size(); ++f) {
    const Foot& foot = m.feet[f];
    const Pose X_W_sole = data.X_W_link[foot.link] * foot.X_L_sole;
    const Eigen::Matrix3d R_W_link = data.X_W_link[foot.link].R;
    const double angle = angleBetween(X_W_sole.R.col(2), Eigen::Vector3d::UnitZ());
    if (angle > 1.0 * M_PI / 180.0)
      out->push_back({"feet.coplanar", "feet." + foot.name + ".up",
                      "the '" + foot.name + "' sole is tilted " + num(degrees(angle), 1) + " deg from the '" + base.name + "' sole at the stance",
                      "up: " + vec3(R_W_link.transpose() * Eigen::Vector3d::UnitZ(), 3) + " (W's z in the foot link's frame), or fix the leg's stance"});
    const double height = X_W_sole.p.z();
    if (std::abs(height) > 0.002) {
      const Eigen::Vector3d center = foot.X_L_sole.p - R_W_link.transpose() * Eigen::Vector3d(0, 0, height);
      out->push_back({"feet.coplanar", "feet." + foot.name + ".sole_center",
                      "the '" + foot.name + "' sole is " + num(height) + " m " + (height > 0 ? "above" : "below") + " the '" + base.name +
                          "' sole at the stance (both must touch the ground)",
                      "sole_center: " + vec3(center) + " (the same point moved onto the ground plane), or fix the leg's stance"});
    }
  }
  const SupportPolygon polygon = SupportPolygon::fromFeet(m, data);
  const double margin = polygon.signedDistance(staticZmp(data));
  if (margin < 0.0)
    out->push_back({"stability.nominal", "nominal",
                    "the nominal pose is statically unstable: the CoM " + vec3(data.com_W) + " is " + num(-margin) +
                        " m outside the support polygon (total mass " + num(m.total_mass, 3) + " kg)",
                    "bring the arms and torso over the feet in `nominal`, check the soles (`poise robot frames`) and the link masses"});
}

// A link's extent: the farthest of its frame origin, its children's joints, its capsules' ends, its
// hand tips and its sole corners, from its centre of mass (at least 2 cm).
double linkExtent(const RobotModel& m, int l) {
  const Link& link = m.links[l];
  std::vector<Eigen::Vector3d> points{Eigen::Vector3d::Zero()};
  for (const Link& c : m.links)
    if (c.parent == l) points.push_back(c.X_parent_joint.p);
  for (const Capsule& c : m.capsules)
    if (c.link == l) points.push_back(c.a_L), points.push_back(c.b_L);
  for (const EndEffector& e : m.end_effectors)
    if (e.link == l) points.push_back(e.p_L_tip);
  for (const Foot& f : m.feet)
    if (f.link == l)
      for (double sx : {-0.5, 0.5})
        for (double sy : {-0.5, 0.5}) points.push_back(f.X_L_sole * Eigen::Vector3d(sx * f.length, sy * f.width, 0));
  double r = 0.02;
  for (const Eigen::Vector3d& p : points) r = std::max(r, (p - link.com_L).norm());
  return r;
}

void checkInertias(const RobotModel& m, std::vector<RobotProblem>* out) {
  for (int l = 0; l < static_cast<int>(m.links.size()); ++l) {
    const Link& link = m.links[l];
    if (!(link.mass > 0.0)) continue;
    const std::string field = "urdf: link '" + link.name + "' <inertial><inertia>";
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(link.inertia_L);
    const Eigen::Vector3d I = eig.eigenvalues();  // ascending
    if (I[0] <= 0.0) {
      out->push_back({"inertia", field, "principal moments " + vec3(I, 6) + " kg m^2: not positive definite",
                      "give the link its real inertia (or a solid box of its size and mass)"});
      continue;
    }
    if (I[0] + I[1] < I[2] * (1.0 - 1e-6)) {
      out->push_back({"inertia", field, "principal moments " + vec3(I, 6) + " kg m^2 break the triangle inequality (I1 + I2 >= I3): no body has them",
                      "give the link its real inertia (or a solid box of its size and mass)"});
      continue;
    }
    // All of the mass at the extent r gives at most m r^2 about any axis through the CoM.
    const double r = linkExtent(m, l), bound = link.mass * r * r;
    if (I[2] > 4.0 * bound) {
      const double factor = I[2] / bound;
      out->push_back({"inertia", field,
                      "largest principal moment " + num(I[2], 6) + " kg m^2 is " + num(factor, 0) + "x what " + num(link.mass, 3) +
                          " kg within " + num(r, 3) + " m of its CoM can have (" + num(bound, 6) + ")",
                      "divide the inertia by about " + num(std::pow(10.0, std::round(std::log10(factor))), 0) +
                          " (a unit slip, e.g. g mm^2 or a factor 1000) or give the real values"});
    }
  }
}

void checkActuated(const RobotModel& m, std::vector<RobotProblem>* out) {
  for (int a = 0; a < m.numActuated(); ++a) {
    const JointInfo& j = m.joints[m.actuated[a]];
    const std::string field = "actuated_joints[" + std::to_string(a) + "]";
    if (!j.mimic_of.empty())
      out->push_back({"actuated", field, "'" + j.name + "' mimics '" + j.mimic_of + "' in the URDF: it follows that joint, it is no motor",
                      "remove '" + j.name + "' from actuated_joints"});
    const JointType type = m.links[j.link].joint_type;
    if (type == JointType::kContinuous)
      out->push_back({"actuated", "joint_limits." + j.name, "'" + j.name + "' is continuous: its range is taken as [-pi, pi]",
                      "give its real range: joint_limits: {" + j.name + ": [LOWER, UPPER]}"});
    else if (type == JointType::kRevolute && j.upper - j.lower > 2.0 * M_PI + 1e-6)
      out->push_back({"limits", "joint_limits." + j.name,
                      "'" + j.name + "' ranges over " + num(degrees(j.upper - j.lower), 0) + " deg, more than a full turn",
                      "give its physical range in joint_limits"});
    if (j.upper - j.lower < 1e-3)
      out->push_back({"limits", "joint_limits." + j.name, "'" + j.name + "' has an empty range [" + num(j.lower) + ", " + num(j.upper) + "]",
                      "give its physical range in joint_limits, or leave it out of actuated_joints"});
  }
  // One range on every actuated joint, shoulders and elbows alike: a URDF's placeholder.
  if (m.numActuated() < 3) return;
  bool same = true;
  const JointInfo& first = m.joints[m.actuated[0]];
  for (int a = 1; same && a < m.numActuated(); ++a) {
    const JointInfo& j = m.joints[m.actuated[a]];
    same = j.lower == first.lower && j.upper == first.upper;
  }
  if (same && first.upper - first.lower > 0.5 * M_PI)
    out->push_back({"limits.placeholder", "joint_limits",
                    "all " + std::to_string(m.numActuated()) + " actuated joints share the range [" + num(first.lower) + ", " + num(first.upper) +
                        "]: a placeholder, not the joints' real ranges",
                    "give each joint its physical range: joint_limits: {" + first.name + ": [LOWER, UPPER], ...}"});
}

}  // namespace

std::vector<RobotProblem> checkRobot(const RobotModel& model, const RobotCheckOptions& options) {
  std::vector<RobotProblem> problems;
  checkActuated(model, &problems);
  checkFeet(model, &problems);
  checkInertias(model, &problems);
  checkCollisions(model, options, &problems);
  return problems;
}

}  // namespace poise
