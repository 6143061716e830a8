// Self-collision: capsule-capsule distances between links that are not parent and child and not
// listed in the config's ignore_pairs.
//
// Contract: functions read link poses from a KinematicsData filled by forwardKinematics() and write
// the capsule end points into it (the per-thread workspace). Distances are surface to surface in
// metres: negative when capsules overlap.
#pragma once

#include <Eigen/Core>
#include <utility>
#include <vector>

#include "common/kinematics.h"

namespace poise {

// Closest points c_p on [p0, p1] and c_q on [q0, q1] (Ericson, Real-Time Collision Detection 5.1.9).
void segmentSegmentClosestPoints(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                                 const Eigen::Vector3d& q1, Eigen::Vector3d* c_p, Eigen::Vector3d* c_q);

// Closest distance between segments [p0, p1] and [q0, q1].
double segmentSegmentDistance(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                              const Eigen::Vector3d& q1);

// Surface distance of capsules i and j (indices into model.capsules) at data's configuration.
double capsulePairDistance(const RobotModel& model, const KinematicsData& data, int i, int j);

struct CollisionDistance {
  double distance = 1e9;  // smallest surface distance over the pairs (1e9 if there are none)
  int capsule_a = -1, capsule_b = -1;
  // Closest points of the two segments (nearestCollisionPair only): the surface distance grows
  // along (p_W_a - p_W_b) moved on capsule_a's link.
  Eigen::Vector3d p_W_a = Eigen::Vector3d::Zero(), p_W_b = Eigen::Vector3d::Zero();
};

// Exact minimum over `pairs` (model.collision_pairs for a full check).
CollisionDistance minCollisionDistance(const RobotModel& model, KinematicsData& data,
                                       const std::vector<std::pair<int, int>>& pairs);

// The pair of `pairs` with the smallest surface distance under `zone` and its closest points;
// capsule_a = -1 when every pair is at least `zone` apart (bounding spheres reject far pairs).
CollisionDistance nearestCollisionPair(const RobotModel& model, KinematicsData& data,
                                       const std::vector<std::pair<int, int>>& pairs, double zone);

// True when the bounding spheres of capsules i and j (end points and radii already in data, as the
// functions below leave them) are more than `gap` apart: the pair's surface distance then is too.
bool boundingSpheresApart(const KinematicsData& data, int i, int j, double gap);

// True when every pair is at least `clearance` apart. Bounding spheres reject far pairs before the
// exact test, so this is the cheap call for the environment's step.
bool collisionFree(const RobotModel& model, KinematicsData& data, const std::vector<std::pair<int, int>>& pairs,
                   double clearance = 0.0);

}  // namespace poise
