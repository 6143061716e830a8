// SupportPolygon: the convex hull of both soles on the ground plane, and the signed distance of a
// ground point (e.g. the ZMP) to its boundary.
//
// Contract: built from the sole rectangles in W (computed from FK, never typed in); vertices are
// counter-clockwise. signedDistance() > 0 inside, < 0 outside, in metres. Immutable once built;
// safe to share between threads.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "common/kinematics.h"

namespace poise {

class SupportPolygon {
 public:
  SupportPolygon() = default;
  // Convex hull (Andrew's monotone chain) of arbitrary ground points.
  static SupportPolygon fromPoints(std::vector<Eigen::Vector2d> points);
  // Hull of the corners of both soles, projected on the ground plane of W.
  static SupportPolygon fromFeet(const RobotModel& model, const KinematicsData& data);

  double signedDistance(const Eigen::Vector2d& p_W) const;
  bool contains(const Eigen::Vector2d& p_W, double margin = 0.0) const { return signedDistance(p_W) >= margin; }
  const std::vector<Eigen::Vector2d>& vertices() const { return vertices_; }
  double area() const;

 private:
  std::vector<Eigen::Vector2d> vertices_;
};

// The four sole corners of `foot` in W.
std::vector<Eigen::Vector3d> soleCorners(const RobotModel& model, const KinematicsData& data, int foot);

}  // namespace poise
