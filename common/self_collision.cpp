#include "common/self_collision.h"

#include <algorithm>
#include <cmath>

namespace poise {
namespace {

void updateCapsules(const RobotModel& model, KinematicsData& data) {
  for (size_t c = 0; c < model.capsules.size(); ++c) {
    const Capsule& cap = model.capsules[c];
    const Pose& X = data.X_W_link[cap.link];
    data.capsule_a_W[c] = X * cap.a_L;
    data.capsule_b_W[c] = X * cap.b_L;
  }
}

// Bounding sphere of each capsule: centre at the segment midpoint, radius half-length + radius.
void updateBoundingSpheres(const RobotModel& model, KinematicsData& data) {
  data.capsule_bound_radius.resize(model.capsules.size());
  for (size_t c = 0; c < model.capsules.size(); ++c)
    data.capsule_bound_radius[c] = 0.5 * (model.capsules[c].b_L - model.capsules[c].a_L).norm() + model.capsules[c].radius;
}

double pairDistanceFromEndpoints(const RobotModel& model, const KinematicsData& data, int i, int j) {
  return segmentSegmentDistance(data.capsule_a_W[i], data.capsule_b_W[i], data.capsule_a_W[j], data.capsule_b_W[j]) -
         model.capsules[i].radius - model.capsules[j].radius;
}

}  // namespace

void segmentSegmentClosestPoints(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                                 const Eigen::Vector3d& q1, Eigen::Vector3d* c_p, Eigen::Vector3d* c_q) {
  constexpr double kEps = 1e-12;
  const Eigen::Vector3d d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  double s = 0.0, t = 0.0;
  if (a <= kEps && e <= kEps) {
    // both degenerate: the points themselves
  } else if (a <= kEps) {
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= kEps) {
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2), denom = a * e - b * b;
      s = denom > kEps ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0.0) {
        t = 0.0;
        s = std::clamp(-c / a, 0.0, 1.0);
      } else if (t > 1.0) {
        t = 1.0;
        s = std::clamp((b - c) / a, 0.0, 1.0);
      }
    }
  }
  *c_p = p0 + d1 * s;
  *c_q = q0 + d2 * t;
}

double segmentSegmentDistance(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                              const Eigen::Vector3d& q1) {
  Eigen::Vector3d c_p, c_q;
  segmentSegmentClosestPoints(p0, p1, q0, q1, &c_p, &c_q);
  return (c_p - c_q).norm();
}

double capsulePairDistance(const RobotModel& model, const KinematicsData& data, int i, int j) {
  const Capsule& a = model.capsules[i];
  const Capsule& b = model.capsules[j];
  const Pose& Xa = data.X_W_link[a.link];
  const Pose& Xb = data.X_W_link[b.link];
  return segmentSegmentDistance(Xa * a.a_L, Xa * a.b_L, Xb * b.a_L, Xb * b.b_L) - a.radius - b.radius;
}

CollisionDistance minCollisionDistance(const RobotModel& model, KinematicsData& data,
                                       const std::vector<std::pair<int, int>>& pairs) {
  updateCapsules(model, data);
  CollisionDistance best;
  for (const auto& [i, j] : pairs) {
    const double d = pairDistanceFromEndpoints(model, data, i, j);
    if (d < best.distance) best = {d, i, j};
  }
  return best;
}

bool boundingSpheresApart(const KinematicsData& data, int i, int j, double gap) {
  const double reach = data.capsule_bound_radius[i] + data.capsule_bound_radius[j] + gap;
  const Eigen::Vector3d d = (data.capsule_a_W[i] + data.capsule_b_W[i]) - (data.capsule_a_W[j] + data.capsule_b_W[j]);
  return 0.25 * d.squaredNorm() > reach * reach;  // d is twice the distance between the midpoints
}

CollisionDistance nearestCollisionPair(const RobotModel& model, KinematicsData& data,
                                       const std::vector<std::pair<int, int>>& pairs, double zone) {
  updateCapsules(model, data);
  if (data.capsule_bound_radius.size() != model.capsules.size()) updateBoundingSpheres(model, data);
  CollisionDistance best;
  best.distance = zone;
  for (const auto& [i, j] : pairs) {
    if (boundingSpheresApart(data, i, j, best.distance)) continue;
    Eigen::Vector3d c_i, c_j;
    segmentSegmentClosestPoints(data.capsule_a_W[i], data.capsule_b_W[i], data.capsule_a_W[j], data.capsule_b_W[j], &c_i, &c_j);
    const double dist = (c_i - c_j).norm() - model.capsules[i].radius - model.capsules[j].radius;
    if (dist < best.distance) {
      best.distance = dist;
      best.capsule_a = i;
      best.capsule_b = j;
      best.p_W_a = c_i;
      best.p_W_b = c_j;
    }
  }
  if (best.capsule_a < 0) best.distance = 1e9;
  return best;
}

bool collisionFree(const RobotModel& model, KinematicsData& data, const std::vector<std::pair<int, int>>& pairs,
                   double clearance) {
  updateCapsules(model, data);
  if (data.capsule_bound_radius.size() != model.capsules.size()) updateBoundingSpheres(model, data);
  for (const auto& [i, j] : pairs) {
    if (boundingSpheresApart(data, i, j, clearance)) continue;
    if (pairDistanceFromEndpoints(model, data, i, j) < clearance) return false;
  }
  return true;
}

}  // namespace poise
