// Hard IK goals beside the benchmark's random ones (docs/ik_service.md, "Hard goals"): goals near
// the workspace boundary and the balance limit, with the torso near the ends of its range, across
// the body and behind the shoulder, as hard user queries look.
//
// Contract:
// - sampleHardGoals(model, seed, n, hand): n goals (fewer only if a part finds too few in its
//   bounded draws: 100,000 resting samples per part), in the parts below, each tagged; the same
//   for the same seed. Every goal is reachable: it is the hand position of a resting (statically
//   stable, collision-free) configuration, kept in q_goal. Starts are random resting configurations.
// - Header only, Eigen and common/ only (no gRPC): bench_ik and bench_ik_service both use it.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <string>
#include <vector>

#include "common/environment.h"
#include "common/kinematics.h"
#include "common/rng.h"
#include "common/zmp.h"

namespace poise::bench {

struct IkGoal {
  Eigen::VectorXd q0;    // start, action order
  Eigen::Vector3d goal;  // m, frame W
  Eigen::VectorXd q_goal;  // a resting configuration that reaches it (action order)
  std::string part;      // hard set only: "torso-limits", "boundary", "balance", "across-behind"
};

// Hard goals: hand positions of resting (statically stable, collision-free) goal configurations
// that a user's hard queries look like, each with a random resting start. Four parts of n / 4:
//   torso-limits   every waist joint (actuated joints that move both hands) in the outer 10% of its
//                  range, at a random end (a robot without a waist: its share goes to the others);
//   boundary       the hand at >= 92% of its arm's reach: its distance from the shoulder (the arm's
//                  first own joint) against the largest seen in 2,000 resting samples;
//   balance        the goal configuration's static margin (CoM projection to the support polygon's
//                  edge) under 10 mm;
//   across-behind  the hand across the body's mid-plane (2 cm past the midpoint of the soles,
//                  towards the other hand's side) or 5 cm behind its shoulder.
inline std::vector<IkGoal> sampleHardGoals(const RobotModelPtr& model, uint64_t seed, int n, const std::string& hand = "right") {
  const RobotModel& m = *model;
  EnvConfig c;
  c.seed = seed;
  c.hand = hand;
  ReachEnv env(model, c);
  const int ee = m.findEndEffector(hand);
  int other = -1;
  for (int e = 0; e < static_cast<int>(m.end_effectors.size()); ++e)
    if (e != ee) other = e;
  const ActuatedMask mine = m.links[m.end_effectors[ee].link].moved_by;
  const ActuatedMask theirs = other >= 0 ? m.links[m.end_effectors[other].link].moved_by : ActuatedMask{};
  std::vector<int> waist;
  int shoulder_link = -1, shoulder_depth = 1 << 30;
  auto depth = [&](int l) { int d = 0; for (; l >= 0; l = m.links[l].parent) ++d; return d; };
  for (int a = 0; a < m.numActuated(); ++a) {
    if (mine[a] && theirs[a]) waist.push_back(a);
    if (mine[a] && !theirs[a]) {
      const int l = m.joints[m.actuated[a]].link, d = depth(l);
      if (d < shoulder_depth) shoulder_depth = d, shoulder_link = l;
    }
  }
  KinematicsData data(m);
  auto load = [&](const Eigen::VectorXd& q) { forwardKinematics(m, data, m.fullConfiguration(q)); };
  // The body's mid-plane: halfway between the soles, in W's y (lateral).
  load(m.actuatedConfiguration(m.q_nominal));
  double mid_y = 0.0;
  for (size_t f = 0; f < m.feet.size(); ++f) mid_y += (data.X_W_link[m.feet[f].link] * m.feet[f].X_L_sole).p.y() / static_cast<double>(m.feet.size());
  const double side = other >= 0 && endEffectorPosition(m, data, other).y() > endEffectorPosition(m, data, ee).y() ? 1.0 : -1.0;
  auto reach = [&]() { return (endEffectorPosition(m, data, ee) - data.X_W_link[shoulder_link].p).norm(); };
  double max_reach = 0.0;
  Eigen::VectorXd q;
  for (int i = 0; i < 2000; ++i)
    if (env.sampleRestingConfiguration(&q).ok()) load(q), max_reach = std::max(max_reach, reach());
  const Eigen::VectorXd lo = m.actuatedLower(), hi = m.actuatedUpper();
  Rng rng(seed ^ 0x9e3779b97f4a7c15ULL);
  std::vector<std::string> parts = {"boundary", "balance", "across-behind"};
  if (!waist.empty()) parts.insert(parts.begin(), "torso-limits");
  std::vector<IkGoal> goals;
  for (size_t p = 0; p < parts.size(); ++p) {
    const int want = n / static_cast<int>(parts.size()) + (static_cast<int>(p) < n % static_cast<int>(parts.size()) ? 1 : 0);
    int got = 0;
    for (int draw = 0; got < want && draw < 100000; ++draw) {
      if (!env.sampleRestingConfiguration(&q).ok()) continue;
      if (parts[p] == "torso-limits") {
        for (int a : waist) {
          const double span = hi[a] - lo[a], u = rng.uniform(0.0, 0.1 * span);
          q[a] = rng.uniform(0.0, 1.0) < 0.5 ? lo[a] + u : hi[a] - u;
        }
        if (!env.isRestingStable(q)) continue;
      }
      load(q);
      const Eigen::Vector3d p_W_hand = endEffectorPosition(m, data, ee);
      bool keep = true;
      if (parts[p] == "boundary") keep = reach() >= 0.92 * max_reach;
      if (parts[p] == "balance") keep = env.supportPolygon().signedDistance(staticZmp(data)) < 0.010;
      if (parts[p] == "across-behind")
        keep = side * (p_W_hand.y() - mid_y) > 0.02 || p_W_hand.x() < data.X_W_link[shoulder_link].p.x() - 0.05;
      if (!keep) continue;
      Eigen::VectorXd q_start;
      if (!env.sampleRestingConfiguration(&q_start).ok()) continue;
      goals.push_back({q_start, p_W_hand, q, parts[p]});
      ++got;
    }
  }
  return goals;
}

}  // namespace poise::bench
