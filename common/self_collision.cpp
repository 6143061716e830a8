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

double segmentSegmentDistance(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                              const Eigen::Vector3d& q1) {
  constexpr double kEps = 1e-12;
  const Eigen::Vector3d d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  double s, t;
  if (a <= kEps && e <= kEps) return r.norm();
  if (a <= kEps) {
    s = 0.0;
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= kEps) {
      t = 0.0;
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
  return ((p0 + d1 * s) - (q0 + d2 * t)).norm();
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

bool collisionFree(const RobotModel& model, KinematicsData& data, const std::vector<std::pair<int, int>>& pairs,
                   double clearance) {
  updateCapsules(model, data);
  if (data.capsule_bound_radius.size() != model.capsules.size()) updateBoundingSpheres(model, data);
  for (const auto& [i, j] : pairs) {
    const double reach = data.capsule_bound_radius[i] + data.capsule_bound_radius[j] + clearance;
    const Eigen::Vector3d d = (data.capsule_a_W[i] + data.capsule_b_W[i]) - (data.capsule_a_W[j] + data.capsule_b_W[j]);
    if (0.25 * d.squaredNorm() > reach * reach) continue;
    if (pairDistanceFromEndpoints(model, data, i, j) < clearance) return false;
  }
  return true;
}

}  // namespace poise
