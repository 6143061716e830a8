#include "common/support_polygon.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace poise {
namespace {

double cross2(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

double pointSegmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (a + t * ab - p).norm();
}

}  // namespace

SupportPolygon SupportPolygon::fromPoints(std::vector<Eigen::Vector2d> pts) {
  std::sort(pts.begin(), pts.end(), [](const auto& a, const auto& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  SupportPolygon poly;
  if (pts.size() < 3) {
    poly.vertices_ = pts;
    return poly;
  }
  std::vector<Eigen::Vector2d> hull(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {  // lower hull
    while (k >= 2 && cross2(hull[k - 2], hull[k - 1], pts[i]) <= 0) --k;
    hull[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i-- > 0;) {  // upper hull
    while (k >= t && cross2(hull[k - 2], hull[k - 1], pts[i]) <= 0) --k;
    hull[k++] = pts[i];
  }
  hull.resize(k - 1);
  poly.vertices_ = std::move(hull);
  return poly;
}

std::vector<Eigen::Vector3d> soleCorners(const RobotModel& model, const KinematicsData& data, int foot) {
  const Foot& f = model.feet[foot];
  const Pose X_W_sole = data.X_W_link[f.link] * f.X_L_sole;
  std::vector<Eigen::Vector3d> corners;
  for (double sx : {-0.5, 0.5})
    for (double sy : {-0.5, 0.5}) corners.push_back(X_W_sole * Eigen::Vector3d(sx * f.length, sy * f.width, 0.0));
  return corners;
}

SupportPolygon SupportPolygon::fromFeet(const RobotModel& model, const KinematicsData& data) {
  std::vector<Eigen::Vector2d> pts;
  for (int f = 0; f < static_cast<int>(model.feet.size()); ++f)
    for (const Eigen::Vector3d& c : soleCorners(model, data, f)) pts.push_back(c.head<2>());
  return fromPoints(std::move(pts));
}

double SupportPolygon::signedDistance(const Eigen::Vector2d& p) const {
  const size_t n = vertices_.size();
  if (n < 3) return -std::numeric_limits<double>::infinity();
  bool inside = true;
  double min_edge = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = vertices_[i];
    const Eigen::Vector2d& b = vertices_[(i + 1) % n];
    const double len = (b - a).norm();
    const double side = cross2(a, b, p) / len;  // > 0 left of a->b, i.e. inside for CCW
    if (side < 0) inside = false;
    min_edge = std::min(min_edge, side);
  }
  if (inside) return min_edge;
  double d = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < n; ++i) d = std::min(d, pointSegmentDistance(p, vertices_[i], vertices_[(i + 1) % n]));
  return -d;
}

double SupportPolygon::area() const {
  double a = 0.0;
  for (size_t i = 0; i < vertices_.size(); ++i) {
    const auto& p = vertices_[i];
    const auto& q = vertices_[(i + 1) % vertices_.size()];
    a += p.x() * q.y() - q.x() * p.y();
  }
  return 0.5 * a;
}

}  // namespace poise
