#include "common/robot_init.h"

#include <urdf_parser/urdf_parser.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <sstream>
#include <vector>

#include "common/atomic_file.h"
#include "common/urdf_pose.h"
#include "common/robot_model.h"
#include "common/self_collision.h"

namespace poise {
namespace {

struct Primitive {
  Pose X_L;                   // in the link frame
  std::vector<Eigen::Vector3d> points_L;  // corners / extreme points, link frame
  double radius = 0.0;        // a capsule radius it suggests
};

struct Node {
  std::string name, joint;
  int parent = -1;
  bool movable = false;
  double lower = 0, upper = 0;
  bool has_limits = false;
  Pose X_parent;              // joint origin in the parent frame
  Pose X_root;                // at q = 0
  std::vector<int> children;
  std::vector<Primitive> collisions;
  Eigen::Vector3d com_L = Eigen::Vector3d::Zero();
  double mass = 0.0;
  Eigen::Matrix3d I_L = Eigen::Matrix3d::Zero();  // about the CoM, axes of the link frame
};

// The solid box with a link's mass and inertia: its axes (columns, link frame) and full sizes.
// Where a URDF has no collision primitives, the inertia is the only record of a link's extent.
struct InertiaBox {
  Eigen::Matrix3d axes_L = Eigen::Matrix3d::Identity();
  Eigen::Vector3d size = Eigen::Vector3d::Zero();
  bool valid = false;
};

InertiaBox inertiaBox(const Node& n) {
  InertiaBox box;
  if (n.mass <= 0.0) return box;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(n.I_L);
  if (eig.info() != Eigen::Success) return box;
  const Eigen::Vector3d I = eig.eigenvalues();
  // A box of sizes a, b, c: I_a = m (b^2 + c^2) / 12, so a^2 = 6 (I_a + I_b + I_c - 2 I_a) / m.
  for (int k = 0; k < 3; ++k) {
    const double sq = 6.0 * (I.sum() - 2.0 * I[k]) / n.mass;
    if (!(sq > 0.0)) return box;
    box.size[k] = std::sqrt(sq);
  }
  box.axes_L = eig.eigenvectors();
  box.valid = true;
  return box;
}

// The box's extent along a unit direction (link frame).
double extentAlong(const InertiaBox& b, const Eigen::Vector3d& d_L) {
  double e = 0.0;
  for (int k = 0; k < 3; ++k) e += std::abs(d_L.dot(b.axes_L.col(k))) * b.size[k];
  return e;
}

Primitive primitiveOf(const urdf::Collision& c) {
  Primitive p;
  p.X_L = toPose(c.origin);
  std::vector<Eigen::Vector3d> local;
  if (!c.geometry) return p;
  if (c.geometry->type == urdf::Geometry::BOX) {
    const auto& b = static_cast<const urdf::Box&>(*c.geometry);
    for (double sx : {-0.5, 0.5})
      for (double sy : {-0.5, 0.5})
        for (double sz : {-0.5, 0.5}) local.push_back({sx * b.dim.x, sy * b.dim.y, sz * b.dim.z});
    p.radius = 0.5 * std::min({b.dim.x, b.dim.y, b.dim.z});
  } else if (c.geometry->type == urdf::Geometry::SPHERE) {
    const double r = static_cast<const urdf::Sphere&>(*c.geometry).radius;
    for (int k = 0; k < 3; ++k)
      for (double s : {-r, r}) {
        Eigen::Vector3d v = Eigen::Vector3d::Zero();
        v[k] = s;
        local.push_back(v);
      }
    p.radius = r;
  } else if (c.geometry->type == urdf::Geometry::CYLINDER) {
    const auto& cy = static_cast<const urdf::Cylinder&>(*c.geometry);
    for (double sx : {-1.0, 1.0})
      for (double sy : {-1.0, 1.0})
        for (double sz : {-0.5, 0.5}) local.push_back({sx * cy.radius, sy * cy.radius, sz * cy.length});
    p.radius = cy.radius;
  } else {
    return p;  // meshes: no primitive to read
  }
  for (const Eigen::Vector3d& v : local) p.points_L.push_back(p.X_L * v);
  return p;
}

std::string num(double v) {
  if (std::abs(v) < 5e-5) v = 0.0;
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}
std::string vec(const Eigen::Vector3d& v) { return "[" + num(v.x()) + ", " + num(v.y()) + ", " + num(v.z()) + "]"; }

}  // namespace

Result<std::string> draftRobotConfig(const RobotInitOptions& o) {
  auto text = readWholeFile(o.urdf_path);
  if (!text.ok()) return invalidArgument("--urdf: " + text.status().message());
  urdf::ModelInterfaceSharedPtr u = urdf::parseURDF(*text);
  if (!u) return invalidArgument("--urdf " + o.urdf_path + ": not a valid URDF (urdfdom rejected it)");

  // The tree at q = 0, root first.
  std::vector<Node> nodes;
  std::map<std::string, int> index;
  std::vector<std::pair<urdf::LinkConstSharedPtr, int>> stack{{u->getRoot(), -1}};
  while (!stack.empty()) {
    auto [ul, parent] = stack.back();
    stack.pop_back();
    Node n;
    n.name = ul->name;
    n.parent = parent;
    if (const auto& j = ul->parent_joint) {
      n.joint = j->name;
      n.X_parent = toPose(j->parent_to_joint_origin_transform);
      n.movable = j->type == urdf::Joint::REVOLUTE || j->type == urdf::Joint::CONTINUOUS || j->type == urdf::Joint::PRISMATIC;
      if (j->limits && j->type != urdf::Joint::CONTINUOUS) {
        n.has_limits = true;
        n.lower = j->limits->lower;
        n.upper = j->limits->upper;
      }
    }
    n.X_root = parent >= 0 ? nodes[parent].X_root * n.X_parent : Pose{};
    if (ul->inertial) {
      const urdf::Inertial& in = *ul->inertial;
      n.mass = in.mass;
      const Pose X_L_inertial = toPose(in.origin);
      n.com_L = X_L_inertial.p;
      Eigen::Matrix3d I;
      I << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
      n.I_L = X_L_inertial.R * I * X_L_inertial.R.transpose();
    }
    for (const auto& c : ul->collision_array)
      if (c) n.collisions.push_back(primitiveOf(*c));
    if (ul->collision_array.empty() && ul->collision) n.collisions.push_back(primitiveOf(*ul->collision));
    const int id = static_cast<int>(nodes.size());
    if (parent >= 0) nodes[parent].children.push_back(id);
    index[n.name] = id;
    nodes.push_back(std::move(n));
    for (auto it = ul->child_links.rbegin(); it != ul->child_links.rend(); ++it) stack.push_back({*it, id});
  }
  auto chain = [&](int leaf) {
    std::vector<int> c;
    for (int l = leaf; l >= 0; l = nodes[l].parent) c.push_back(l);
    std::reverse(c.begin(), c.end());
    return c;
  };
  auto movableOn = [&](const std::vector<int>& c) {
    int n = 0;
    for (int l : c) n += nodes[l].movable;
    return n;
  };
  std::vector<int> leaves;
  for (int l = 0; l < static_cast<int>(nodes.size()); ++l)
    if (nodes[l].children.empty()) leaves.push_back(l);

  // Feet: the two lowest leaves of chains with >= 3 movable joints, on opposite sides.
  std::vector<int> leg_leaves;
  for (int l : leaves)
    if (movableOn(chain(l)) >= 3) leg_leaves.push_back(l);
  std::sort(leg_leaves.begin(), leg_leaves.end(), [&](int a, int b) { return nodes[a].X_root.p.z() < nodes[b].X_root.p.z(); });
  int foot_a = -1, foot_b = -1;
  auto horizontal = [](const Eigen::Vector3d& v) { return Eigen::Vector3d(v.x(), v.y(), 0.0); };
  for (int l : leg_leaves) {
    if (foot_a < 0) {
      foot_a = l;
    } else if (horizontal(nodes[l].X_root.p - nodes[foot_a].X_root.p).norm() > 0.03) {
      foot_b = l;
      break;
    }
  }
  if (foot_a < 0 || foot_b < 0)
    return invalidArgument("--urdf " + o.urdf_path + ": no two legs found (leaf links with 3 or more movable joints above them, 3 cm or more apart, the lowest of the robot)");
  // The robot's axes in the root frame: up is z (URDFs are z-up); lateral joins the feet; forward is
  // the side the feet's masses lie on (toes ahead of the ankles); left = up x forward.
  const Eigen::Vector3d lateral = horizontal(nodes[foot_a].X_root.p - nodes[foot_b].X_root.p).normalized();
  Eigen::Vector3d forward = Eigen::Vector3d::UnitZ().cross(lateral);
  {
    double toes = 0.0;
    for (int f : {foot_a, foot_b}) toes += forward.dot(nodes[f].X_root.R * nodes[f].com_L);
    if (toes < 0) forward = -forward;
  }
  const Eigen::Vector3d left_axis = Eigen::Vector3d::UnitZ().cross(forward);
  auto side = [&](int l) { return left_axis.dot(nodes[l].X_root.p); };
  const int left_foot = side(foot_a) > side(foot_b) ? foot_a : foot_b;
  const int right_foot = left_foot == foot_a ? foot_b : foot_a;
  std::set<int> leg_links;
  for (int f : {left_foot, right_foot}) {
    const auto c = chain(f);
    // The leg: from its first movable joint down (the links above it are the trunk's).
    bool in = false;
    for (int l : c) {
      in = in || nodes[l].movable;
      if (in) leg_links.insert(l);
    }
  }

  // Arms: the other leaves with >= 2 movable joints, farthest from the x-z plane, opposite sides.
  std::vector<int> arm_leaves;
  for (int l : leaves) {
    if (leg_links.count(l)) continue;
    if (movableOn(chain(l)) >= 2) arm_leaves.push_back(l);
  }
  const double mid = (side(foot_a) + side(foot_b)) / 2;
  std::sort(arm_leaves.begin(), arm_leaves.end(), [&](int a, int b) { return std::abs(side(a) - mid) > std::abs(side(b) - mid); });
  int hand_a = -1, hand_b = -1;
  for (int l : arm_leaves) {
    if (hand_a < 0) hand_a = l;
    else if ((side(l) - mid) * (side(hand_a) - mid) < 0) {
      hand_b = l;
      break;
    }
  }
  if (hand_a < 0 || hand_b < 0)
    return invalidArgument("--urdf " + o.urdf_path + ": no two arms found (leaf links with 2 or more movable joints above them, on either side)");
  const int left_hand = side(hand_a) > side(hand_b) ? hand_a : hand_b;
  const int right_hand = left_hand == hand_a ? hand_b : hand_a;

  // The action: the waist (movable joints shared by both arms' chains), then the right arm, then the left.
  const auto right_chain = chain(right_hand), left_chain = chain(left_hand);
  size_t common = 0;
  while (common < right_chain.size() && common < left_chain.size() && right_chain[common] == left_chain[common]) ++common;
  std::vector<int> actuated;
  for (size_t i = 0; i < common; ++i)
    if (nodes[right_chain[i]].movable) actuated.push_back(right_chain[i]);
  for (const auto* c : {&right_chain, &left_chain})
    for (size_t i = common; i < c->size(); ++i)
      if (nodes[(*c)[i]].movable) actuated.push_back((*c)[i]);
  const std::set<int> actuated_set(actuated.begin(), actuated.end());

  std::ostringstream y;
  y << "# Draft robot config made by `poise robot init` from " << o.urdf_path << ".\n"
    << "# Every value below is a guess (the comments say from what): check them with\n"
    << "# `poise robot frames --robot THIS` and `poise robot check --robot THIS`, and edit.\n";
  y << "name: " << (o.name.empty() ? u->getName() : o.name) << "\n";
  y << "urdf: " << o.urdf_in_config << "\n";
  y << "base_foot: right\n";
  y << "# The waist (joints both arms hang from) and the two arms, from the torso out.\n";
  y << "actuated_joints: [";
  for (size_t i = 0; i < actuated.size(); ++i) y << (i ? ", " : "") << nodes[actuated[i]].joint;
  y << "]\n";
  {
    bool same = actuated.size() >= 3;
    for (int l : actuated)
      same = same && nodes[l].has_limits && nodes[l].lower == nodes[actuated[0]].lower && nodes[l].upper == nodes[actuated[0]].upper;
    if (same)
      y << "# Every actuated joint has the URDF range [" << num(nodes[actuated[0]].lower) << ", " << num(nodes[actuated[0]].upper)
        << "]: a placeholder? Give the real ranges:\n# joint_limits: {" << nodes[actuated[0]].joint << ": [LOWER, UPPER], ...}\n";
  }
  // Unlisted joints sit at 0, which must lie within their limits.
  auto clamped = [&](bool want_actuated) {
    std::string out;
    for (int l = 0; l < static_cast<int>(nodes.size()); ++l) {
      const Node& n = nodes[l];
      if (!n.movable || !n.has_limits || actuated_set.count(l) != (want_actuated ? 1u : 0u)) continue;
      if (n.lower <= 0.0 && 0.0 <= n.upper) continue;
      out += (out.empty() ? "" : ", ") + n.joint + ": " + num(std::clamp(0.0, n.lower, n.upper));
    }
    return out;
  };
  y << "stance: {" << clamped(false) << "}   # legs and the rest at 0 (moved into their limits where 0 is outside)\n";
  y << "nominal: {" << clamped(true) << "}   # the URDF's zero pose; change it if the arms are out sideways\n";
  // A hand link that carries the forearm (its centre of mass well off its origin): the tip is
  // guessed at twice the centre of mass, the far end of a uniform forearm.
  auto tipOf = [&](int l) -> Eigen::Vector3d { return nodes[l].com_L.norm() > 0.01 ? Eigen::Vector3d(2.0 * nodes[l].com_L) : Eigen::Vector3d::Zero(); };
  y << "end_effectors:   # the arm chains' last links; tip at twice the link's centre of mass when it is off the origin, else the origin: measure it with frames\n";
  y << "  right: {link: " << nodes[right_hand].name << ", tip: " << vec(tipOf(right_hand)) << "}\n";
  y << "  left:  {link: " << nodes[left_hand].name << ", tip: " << vec(tipOf(left_hand)) << "}\n";

  const Eigen::Vector3d z_root = Eigen::Vector3d::UnitZ(), x_root = forward;
  y << "feet:\n";
  for (const auto& [side, f] : {std::pair<const char*, int>{"right", right_foot}, {"left", left_foot}}) {
    const Node& n = nodes[f];
    std::vector<Eigen::Vector3d> pts_root;
    for (const Primitive& p : n.collisions)
      for (const Eigen::Vector3d& v : p.points_L) pts_root.push_back(n.X_root * v);
    Eigen::Vector3d center_L;
    double length = 0.12, width = 0.06;
    std::string from;
    if (!pts_root.empty()) {
      // Extents along the robot's forward and left axes, the sole at the lowest point.
      double f0 = 1e9, f1 = -1e9, l0 = 1e9, l1 = -1e9, z0 = 1e9;
      for (const auto& p : pts_root) {
        f0 = std::min(f0, forward.dot(p)), f1 = std::max(f1, forward.dot(p));
        l0 = std::min(l0, left_axis.dot(p)), l1 = std::max(l1, left_axis.dot(p));
        z0 = std::min(z0, p.z());
      }
      const Eigen::Vector3d center_root = forward * ((f0 + f1) / 2) + left_axis * ((l0 + l1) / 2) + Eigen::Vector3d(0, 0, z0);
      center_L = n.X_root.inverse() * center_root;
      length = f1 - f0;
      width = l1 - l0;
      from = "the foot's collision primitives";
    } else if (const InertiaBox box = inertiaBox(n); box.valid) {
      // The solid box of the foot's mass and inertia, its bottom face the sole.
      const Eigen::Vector3d up_L = n.X_root.R.transpose() * Eigen::Vector3d::UnitZ();
      center_L = n.com_L - 0.5 * extentAlong(box, up_L) * up_L;
      length = extentAlong(box, n.X_root.R.transpose() * forward);
      width = extentAlong(box, n.X_root.R.transpose() * left_axis);
      from = "the solid box of the foot link's mass and inertia (no collision primitives): measure the real sole";
    } else {
      center_L = n.X_root.R.transpose() * Eigen::Vector3d(0, 0, -0.03);
      from = "GUESSED (no collision primitives, no inertia): 3 cm below the foot link's origin, 0.12 x 0.06 m";
    }
    y << "  " << side << ": {link: " << n.name << ", sole_center: " << vec(center_L) << ", forward: " << vec(n.X_root.R.transpose() * x_root)
      << ", up: " << vec(n.X_root.R.transpose() * z_root) << ", length: " << num(length) << ", width: " << num(width) << "}   # sole from " << from
      << "\n";
  }

  // Capsules on the legs, the arms and the trunk between them.
  std::set<int> body(leg_links.begin(), leg_links.end());
  for (const auto* c : {&right_chain, &left_chain}) body.insert(c->begin(), c->end());
  for (int f : {left_foot, right_foot})
    for (int l : chain(f)) body.insert(l);
  struct Cap {
    int link;
    Eigen::Vector3d a, b;
    double r;
  };
  std::vector<Cap> caps;
  double total_mass = 0.0;
  for (const Node& n : nodes) total_mass += n.mass;
  for (int l : body) {
    const Node& n = nodes[l];
    std::vector<Eigen::Vector3d> ends;
    for (int c : n.children)
      if (body.count(c)) ends.push_back(nodes[c].X_parent.p);
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (const auto& e : ends) b += e / static_cast<double>(ends.size());
    double prim = 0.0;
    for (const Primitive& p : n.collisions) prim = std::max(prim, p.radius);
    if (ends.empty()) b = tipOf(l);  // a leaf (a hand carrying its forearm): to its guessed tip
    if (ends.size() >= 3) {
      // A trunk link (hips, shoulders, head hang from it): a vertical segment over its children,
      // as wide as they are spread.
      double z0 = 1e9, z1 = -1e9, spread = 0.0;
      Eigen::Vector2d xy = Eigen::Vector2d::Zero();
      for (const auto& e : ends) z0 = std::min(z0, e.z()), z1 = std::max(z1, e.z()), xy += e.head<2>() / static_cast<double>(ends.size());
      for (const auto& e : ends) spread = std::max(spread, (e.head<2>() - xy).norm());
      const double r = std::clamp(0.8 * spread, 0.03, 0.12);
      caps.push_back({l, Eigen::Vector3d(xy.x(), xy.y(), z0 + r), Eigen::Vector3d(xy.x(), xy.y(), std::max(z0 + r, z1 - r)), r});
      continue;
    }
    const double len = b.norm();
    // A joint-only link, or a short light one between two joints (a servo horn, a wrist's middle
    // link): its neighbours' capsules cover it, and every capsule adds pairs to check per step.
    const bool hand = l == left_hand || l == right_hand;
    if (!hand && prim == 0.0 && (len < 0.01 || (len < 0.04 && n.mass < 0.03 * total_mass))) continue;
    double r = prim > 0 ? std::clamp(prim, 0.005, 0.1) : std::clamp(0.25 * len, 0.015, 0.08);
    if (l == left_hand || l == right_hand) r = prim > 0 ? r : 0.025;
    Eigen::Vector3d a = Eigen::Vector3d::Zero();
    if (len > 2 * r) a = b.normalized() * r, b -= b.normalized() * r;  // keep clear of the joints at both ends
    caps.push_back({l, a, b, r});
  }
  // Heavy links off the legs and arms (a head): a capsule the size of their inertia box, along its
  // longest axis and as thick as its middle one, so the hands keep clear of them.
  for (int l = 0; l < static_cast<int>(nodes.size()); ++l) {
    if (body.count(l) || nodes[l].mass < 0.02 * total_mass) continue;
    const InertiaBox box = inertiaBox(nodes[l]);
    if (!box.valid) continue;  // eigenvalues ascending: the longest side is about the smallest moment
    const double r = std::clamp(0.5 * box.size[1], 0.015, 0.12), half = std::max(0.0, 0.5 * box.size[0] - r);
    const Eigen::Vector3d axis = box.axes_L.col(0);
    caps.push_back({l, nodes[l].com_L - half * axis, nodes[l].com_L + half * axis, r});
  }
  // Pairs that touch at q = 0 and are neighbours (nearest capsule-carrying ancestor) or that no
  // joint between them moves: `check` would find them overlapping everywhere.
  auto capsuleParent = [&](int l) {
    for (int p = nodes[l].parent; p >= 0; p = nodes[p].parent)
      for (const Cap& c : caps)
        if (c.link == p) return p;
    return -1;
  };
  std::vector<std::pair<std::string, std::string>> ignore;
  for (size_t i = 0; i < caps.size(); ++i)
    for (size_t j = i + 1; j < caps.size(); ++j) {
      const int a = caps[i].link, b = caps[j].link;
      if (a == b || nodes[a].parent == b || nodes[b].parent == a) continue;
      const Pose &Xa = nodes[a].X_root, &Xb = nodes[b].X_root;
      const double d = segmentSegmentDistance(Xa * caps[i].a, Xa * caps[i].b, Xb * caps[j].a, Xb * caps[j].b) - caps[i].r - caps[j].r;
      if (d > 0) continue;
      // No actuated joint between them: they stay as they are at q = 0.
      bool moved = false;
      {
        std::set<int> up_a;
        for (int l = a; l >= 0; l = nodes[l].parent) up_a.insert(l);
        int common = b;
        while (common >= 0 && !up_a.count(common)) common = nodes[common].parent;
        for (int start : {a, b})
          for (int l = start; l != common && l >= 0; l = nodes[l].parent) moved = moved || actuated_set.count(l) > 0;
      }
      if (!moved || capsuleParent(a) == b || capsuleParent(b) == a) ignore.push_back({nodes[a].name, nodes[b].name});
    }
  y << "collision:\n  capsules:   # from each link's origin to its child joint; radius from a collision primitive, else a quarter of the length;\n"
    << "              # heavy links off the limbs (a head) from their inertia's solid box\n";
  for (const Cap& c : caps)
    y << "    - {link: " << nodes[c.link].name << ", a: " << vec(c.a) << ", b: " << vec(c.b) << ", radius: " << num(c.r) << "}\n";
  y << "  ignore_pairs:   # pairs touching at q = 0 that are neighbours across links without capsules, or that no actuated joint moves apart\n";
  if (ignore.empty()) y << "    []\n";
  for (const auto& [a, b] : ignore) y << "    - [" << a << ", " << b << "]\n";
  return y.str();
}

}  // namespace poise
