#include "core/visibility.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include "core/errors.h"

namespace facerelay {
namespace {

/// An orthographic depth buffer looking along −d (from +d at infinity towards the
/// mesh): pixel (i, j) covers the square of side `pixel` at the corner `origin` of the
/// plane spanned by u and w. Depth is −p·d: smaller is nearer.
class DepthBuffer {
 public:
  DepthBuffer(const Eigen::Vector3d& d, const Eigen::Vector3d& centre, double radius, int size)
      : d_(d),
        size_(size),
        pixel_(2.0 * radius / size),
        depth_(static_cast<std::size_t>(size) * size) {
    u_ = d.unitOrthogonal();
    w_ = d.cross(u_);
    origin_ = Eigen::Vector2d(centre.dot(u_) - radius, centre.dot(w_) - radius);
  }

  void clear() { std::fill(depth_.begin(), depth_.end(), std::numeric_limits<float>::infinity()); }

  /// x, y in pixels and depth of a point.
  Eigen::Vector3d project(const Eigen::RowVector3d& p) const {
    const Eigen::Vector3d q = p.transpose();
    return {(q.dot(u_) - origin_.x()) / pixel_, (q.dot(w_) - origin_.y()) / pixel_, -q.dot(d_)};
  }

  /// Draws a triangle (either winding): the nearest depth at every pixel centre inside.
  void draw(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
    const double area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
    if (area == 0.0) return;
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
    const int x1 =
        std::min(size_ - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
    const int y1 =
        std::min(size_ - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
    for (int y = y0; y <= y1; ++y) {
      const double py = y + 0.5;
      for (int x = x0; x <= x1; ++x) {
        const double px = x + 0.5;
        // Barycentric coordinates of the pixel centre.
        const double l1 = ((px - a.x()) * (c.y() - a.y()) - (py - a.y()) * (c.x() - a.x())) / area;
        const double l2 = ((b.x() - a.x()) * (py - a.y()) - (b.y() - a.y()) * (px - a.x())) / area;
        const double l0 = 1.0 - l1 - l2;
        if (l0 < 0.0 || l1 < 0.0 || l2 < 0.0) continue;
        const auto z = static_cast<float>(l0 * a.z() + l1 * b.z() + l2 * c.z());
        float& stored = depth_[static_cast<std::size_t>(y) * size_ + x];
        stored = std::min(stored, z);
      }
    }
  }

  /// Whether a projected point is no more than `tolerance` (mesh units) behind the
  /// nearest surface at its pixel; a point off the buffer or on an empty pixel is seen.
  bool is_seen(const Eigen::Vector3d& p, double tolerance) const {
    const auto x = static_cast<int>(std::floor(p.x()));
    const auto y = static_cast<int>(std::floor(p.y()));
    if (x < 0 || y < 0 || x >= size_ || y >= size_) return true;
    return p.z() <= depth_[static_cast<std::size_t>(y) * size_ + x] + tolerance;
  }

  double pixel() const { return pixel_; }

 private:
  Eigen::Vector3d d_, u_, w_;
  Eigen::Vector2d origin_;
  int size_;
  double pixel_;
  std::vector<float> depth_;
};

}  // namespace

Vertices fibonacci_directions(int n) {
  Vertices D(n, 3);
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    D.row(i) << r * std::cos(golden * i), r * std::sin(golden * i), z;
  }
  return D;
}

std::vector<int> seen_from_outside(const Vertices& V, const Triangles& occluders,
                                   std::span<const int> query, const VisibilityOptions& options) {
  const std::string who = "seen_from_outside: ";
  if (options.directions < 1 || options.resolution < 1 ||
      !(options.depth_tolerance_pixels >= 0.0)) {
    throw InvalidInputError(who + "directions " + std::to_string(options.directions) +
                            ", resolution " + std::to_string(options.resolution) +
                            " and the depth tolerance must be positive");
  }
  const Eigen::Index n = V.rows();
  for (const int q : query) {
    if (q < 0 || q >= n)
      throw InvalidInputError(who + "query vertex " + std::to_string(q) + " is out of range");
  }
  if (occluders.size() > 0 && (occluders.minCoeff() < 0 || occluders.maxCoeff() >= n)) {
    throw InvalidInputError(who + "an occluder's corner is out of range");
  }
  std::vector<int> seen(query.size(), 0);
  if (n == 0) return seen;
  const Eigen::Vector3d lo = V.colwise().minCoeff().transpose();
  const Eigen::Vector3d hi = V.colwise().maxCoeff().transpose();
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  const double radius = std::max(0.5 * (hi - lo).norm(), 1e-12) * 1.01;
  const Vertices directions = fibonacci_directions(options.directions);
  std::vector<Eigen::Vector3d> projected(static_cast<std::size_t>(n));
  for (Eigen::Index k = 0; k < directions.rows(); ++k) {
    DepthBuffer buffer(directions.row(k).transpose(), centre, radius, options.resolution);
    buffer.clear();
    for (Eigen::Index v = 0; v < n; ++v)
      projected[static_cast<std::size_t>(v)] = buffer.project(V.row(v));
    for (Eigen::Index t = 0; t < occluders.rows(); ++t) {
      buffer.draw(projected[static_cast<std::size_t>(occluders(t, 0))],
                  projected[static_cast<std::size_t>(occluders(t, 1))],
                  projected[static_cast<std::size_t>(occluders(t, 2))]);
    }
    const double tolerance = options.depth_tolerance_pixels * buffer.pixel();
    for (std::size_t i = 0; i < query.size(); ++i) {
      if (buffer.is_seen(projected[static_cast<std::size_t>(query[i])], tolerance)) ++seen[i];
    }
  }
  return seen;
}

}  // namespace facerelay
