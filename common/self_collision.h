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

// Closest distance between segments [p0, p1] and [q0, q1] (Ericson, Real-Time Collision Detection 5.1.9).
double segmentSegmentDistance(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                              const Eigen::Vector3d& q1);

// Surface distance of capsules i and j (indices into model.capsules) at data's configuration.
double capsulePairDistance(const RobotModel& model, const KinematicsData& data, int i, int j);

struct CollisionDistance {
  double distance = 1e9;  // smallest surface distance over the pairs (1e9 if there are none)
  int capsule_a = -1, capsule_b = -1;
};

// Exact minimum over `pairs` (model.collision_pairs for a full check).
CollisionDistance minCollisionDistance(const RobotModel& model, KinematicsData& data,
                                       const std::vector<std::pair<int, int>>& pairs);

// True when every pair is at least `clearance` apart. Bounding spheres reject far pairs before the
// exact test, so this is the cheap call for the environment's step.
bool collisionFree(const RobotModel& model, KinematicsData& data, const std::vector<std::pair<int, int>>& pairs,
                   double clearance = 0.0);

}  // namespace poise
