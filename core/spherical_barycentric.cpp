#include "core/spherical_barycentric.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <utility>

#include "core/errors.h"

namespace facerelay {
namespace {

using Eigen::Vector3d;

// Directions of the symbolic perturbation p + ε u + ε² v + ε³ w. Any three independent
// directions work; these have no simple relation to the axes or to each other, so no key
// edge of a real mesh lies in a plane through one of them.
const Vector3d kPerturbU{0.6123724356957946, 0.3535533905932738, 0.7071067811865476};
const Vector3d kPerturbV{-0.2588190451025208, 0.9351846761934443, 0.2418058515164532};
const Vector3d kPerturbW{0.7487012487012487, -0.0301507537688442, -0.6621622417289901};

bool lexicographically_less(const Vector3d& a, const Vector3d& b) {
  if (a.x() != b.x()) return a.x() < b.x();
  if (a.y() != b.y()) return a.y() < b.y();
  return a.z() < b.z();
}

// det(a, b, p) in difference form: the differences a − p and b − p are (nearly) exact for
// close points, so the cross product of short vectors keeps its relative accuracy.
double orientation_determinant(const Vector3d& a, const Vector3d& b, const Vector3d& p) {
  return p.dot((a - p).cross(b - p));
}

std::string vector_text(const Eigen::Vector3d& v) {
  std::ostringstream out;
  out.precision(17);
  out << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return out.str();
}

// The bounding cap of a set of directions: centre and angular radius. Used with an
// intersection test that only needs to be conservative.
struct Cap {
  Vector3d centre;
  double radius = 0.0;
};

bool caps_meet(const Cap& a, const Cap& b) {
  // A small slack keeps the test conservative under rounding of centres and radii.
  constexpr double kSlack = 1e-9;
  return angular_distance(a.centre, b.centre) <= a.radius + b.radius + kSlack;
}

// Cube-map face f (0..5): axis f / 2, sign + for even f. Point of the face at gnomonic
// coordinates (u, v), u along axis + 1, v along axis + 2 (mod 3).
Vector3d face_point(int face, double u, double v) {
  const int axis = face / 2;
  Vector3d q;
  q[axis] = (face % 2 == 0) ? 1.0 : -1.0;
  q[(axis + 1) % 3] = u;
  q[(axis + 2) % 3] = v;
  return q.normalized();
}

Vector3d row(const Vertices& V, int i) { return V.row(i).transpose(); }

}  // namespace

double spherical_triangle_area(const Vector3d& a, const Vector3d& b, const Vector3d& c) {
  const double numerator = a.dot((b - a).cross(c - a));
  const double denominator = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
  return 2.0 * std::atan2(numerator, denominator);
}

Vector3d spherical_barycentric(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                               const Vector3d& c) {
  const Vector3d e{spherical_triangle_area(p, b, c), spherical_triangle_area(a, p, c),
                   spherical_triangle_area(a, b, p)};
  const double sum = e.sum();
  if (sum == 0.0 || !std::isfinite(sum)) {
    throw InvalidInputError("spherical_barycentric: sub-triangle areas sum to " +
                            std::to_string(sum) + " for p " + vector_text(p) +
                            " (degenerate triangle " + vector_text(a) + ", " + vector_text(b) +
                            ", " + vector_text(c) + ")");
  }
  return e / sum;
}

int spherical_orientation(const Vector3d& a, const Vector3d& b, const Vector3d& p) {
  // Always evaluate with the smaller endpoint first and flip the sign otherwise, so that the
  // arcs a→b and b→a give exactly opposite answers whatever the compiler does with the
  // floating-point expression (contraction into FMA included).
  const bool is_swapped = lexicographically_less(b, a);
  const Vector3d& first = is_swapped ? b : a;
  const Vector3d& second = is_swapped ? a : b;
  const int flip = is_swapped ? -1 : 1;
  const double det = orientation_determinant(first, second, p);
  if (det != 0.0) return det > 0.0 ? flip : -flip;
  // det(a, b, p + ε u + ε² v + ε³ w) = det(a, b, p) + ε det(a, b, u) + ...
  const Vector3d normal = first.cross(second);
  for (const Vector3d* direction : {&kPerturbU, &kPerturbV, &kPerturbW}) {
    const double term = direction->dot(normal);
    if (term != 0.0) return term > 0.0 ? flip : -flip;
  }
  return 0;
}

bool spherical_triangle_contains(const Vector3d& a, const Vector3d& b, const Vector3d& c,
                                 const Vector3d& p) {
  return spherical_orientation(a, b, p) > 0 && spherical_orientation(b, c, p) > 0 &&
         spherical_orientation(c, a, p) > 0;
}

double angular_distance(const Vector3d& p, const Vector3d& q) {
  return std::atan2(p.cross(q).norm(), p.dot(q));
}

KeyMeshLocator::KeyMeshLocator(const Vertices& K, const Triangles& T,
                               const KeyMeshLocatorOptions& options)
    : K_(K), T_(T) {
  const std::string who = "KeyMeshLocator: ";
  for (Eigen::Index i = 0; i < K_.rows(); ++i) {
    const double norm = K_.row(i).norm();
    if (!std::isfinite(norm) || std::abs(norm - 1.0) > 1e-6) {
      throw InvalidInputError(who + "key point " + std::to_string(i) + " " +
                              vector_text(row(K_, static_cast<int>(i))) + " has norm " +
                              std::to_string(norm) + ", expected a unit vector");
    }
  }
  if (options.grid_resolution < 0) {
    throw InvalidInputError(who + "grid_resolution " + std::to_string(options.grid_resolution) +
                            " is negative");
  }

  // Directed edges: each may be used once; an edge whose reverse is missing is boundary.
  std::map<std::pair<int, int>, int> directed;
  for (Eigen::Index t = 0; t < T_.rows(); ++t) {
    const std::string triangle = "triangle " + std::to_string(t);
    for (int k = 0; k < 3; ++k) {
      const int v = T_(t, k);
      if (v < 0 || v >= K_.rows()) {
        throw InvalidInputError(who + triangle + " has corner index " + std::to_string(v) +
                                " out of range [0, " + std::to_string(K_.rows()) + ")");
      }
    }
    const int a = T_(t, 0), b = T_(t, 1), c = T_(t, 2);
    if (a == b || b == c || c == a) {
      throw InvalidInputError(who + triangle + " repeats a corner (" + std::to_string(a) + ", " +
                              std::to_string(b) + ", " + std::to_string(c) + ")");
    }
    // det(a, b, c) > 0 means counter-clockwise and inside an open hemisphere, the
    // precondition of spherical_triangle_contains.
    const double det = orientation_determinant(row(K_, a), row(K_, b), row(K_, c));
    if (!(det > 0.0)) {
      throw InvalidInputError(who + triangle + " (" + std::to_string(a) + ", " + std::to_string(b) +
                              ", " + std::to_string(c) +
                              ") is clockwise, degenerate or not inside a hemisphere (det " +
                              std::to_string(det) + ")");
    }
    for (int k = 0; k < 3; ++k) {
      const std::pair<int, int> edge{T_(t, k), T_(t, (k + 1) % 3)};
      if (!directed.emplace(edge, static_cast<int>(t)).second) {
        throw InvalidInputError(who + "directed edge " + std::to_string(edge.first) + "→" +
                                std::to_string(edge.second) + " is used by triangles " +
                                std::to_string(directed[edge]) + " and " + std::to_string(t) +
                                " (overlapping or inconsistently oriented)");
      }
    }
  }
  double edge_angle_sum = 0.0;
  int edge_count = 0;
  for (const auto& [edge, t] : directed) {
    const bool has_twin = directed.contains({edge.second, edge.first});
    if (!has_twin) boundary_.push_back({edge.first, edge.second, t});
    if (!has_twin || edge.first < edge.second) {
      edge_angle_sum += angular_distance(row(K_, edge.first), row(K_, edge.second));
      ++edge_count;
    }
  }
  mean_edge_angle_ = edge_count > 0 ? edge_angle_sum / edge_count : 0.0;

  n_ = options.grid_resolution > 0
           ? options.grid_resolution
           : std::clamp(static_cast<int>(std::lround(std::sqrt(static_cast<double>(T_.rows())))), 2,
                        32);

  std::vector<Cap> triangle_caps(static_cast<std::size_t>(T_.rows()));
  for (Eigen::Index t = 0; t < T_.rows(); ++t) {
    Cap& cap = triangle_caps[static_cast<std::size_t>(t)];
    cap.centre = (row(K_, T_(t, 0)) + row(K_, T_(t, 1)) + row(K_, T_(t, 2))).normalized();
    for (int k = 0; k < 3; ++k) {
      cap.radius = std::max(cap.radius, angular_distance(cap.centre, row(K_, T_(t, k))));
    }
  }

  const int cell_count = 6 * n_ * n_;
  cell_offsets_.assign(static_cast<std::size_t>(cell_count) + 1, 0);
  for (int cell = 0; cell < cell_count; ++cell) {
    const int face = cell / (n_ * n_);
    const int i = (cell / n_) % n_;
    const int j = cell % n_;
    const double u0 = -1.0 + 2.0 * i / n_, u1 = -1.0 + 2.0 * (i + 1) / n_;
    const double v0 = -1.0 + 2.0 * j / n_, v1 = -1.0 + 2.0 * (j + 1) / n_;
    // A cube-map cell is the cone over its four corners (its edges are great-circle arcs),
    // so the cap through the corners around its centre holds all of it.
    Cap cell_cap{face_point(face, 0.5 * (u0 + u1), 0.5 * (v0 + v1)), 0.0};
    for (const auto& [u, v] : {std::pair{u0, v0}, {u0, v1}, {u1, v0}, {u1, v1}}) {
      cell_cap.radius =
          std::max(cell_cap.radius, angular_distance(cell_cap.centre, face_point(face, u, v)));
    }
    for (Eigen::Index t = 0; t < T_.rows(); ++t) {
      if (caps_meet(cell_cap, triangle_caps[static_cast<std::size_t>(t)])) {
        cell_triangles_.push_back(static_cast<int>(t));
      }
    }
    cell_offsets_[static_cast<std::size_t>(cell) + 1] = static_cast<int>(cell_triangles_.size());
  }
}

int KeyMeshLocator::cell_of(const Vector3d& p) const {
  int axis = 0;
  if (std::abs(p.y()) > std::abs(p[axis])) axis = 1;
  if (std::abs(p.z()) > std::abs(p[axis])) axis = 2;
  const double scale = std::abs(p[axis]);
  const int face = 2 * axis + (p[axis] < 0.0 ? 1 : 0);
  const auto index = [&](double coordinate) {
    const int k = static_cast<int>(std::floor((coordinate / scale + 1.0) * 0.5 * n_));
    return std::clamp(k, 0, n_ - 1);
  };
  return (face * n_ + index(p[(axis + 1) % 3])) * n_ + index(p[(axis + 2) % 3]);
}

std::span<const int> KeyMeshLocator::candidates(const Vector3d& p) const {
  if (!p.allFinite() || p.isZero(0.0)) return {};
  const auto cell = static_cast<std::size_t>(cell_of(p));
  return {cell_triangles_.data() + cell_offsets_[cell],
          static_cast<std::size_t>(cell_offsets_[cell + 1] - cell_offsets_[cell])};
}

std::optional<KeyMeshLocation> KeyMeshLocator::locate(const Vector3d& p) const {
  for (const int t : candidates(p)) {
    const Vector3d a = row(K_, T_(t, 0)), b = row(K_, T_(t, 1)), c = row(K_, T_(t, 2));
    if (!spherical_triangle_contains(a, b, c, p)) continue;
    // Inside, every coordinate is >= 0 up to rounding (points on an edge); clamp that.
    Vector3d coordinates = spherical_barycentric(p, a, b, c).cwiseMax(0.0);
    coordinates /= coordinates.sum();
    return KeyMeshLocation{t, coordinates};
  }
  return std::nullopt;
}

std::optional<BoundaryFeature> KeyMeshLocator::nearest_feature(const Vector3d& p) const {
  std::optional<BoundaryFeature> best;
  const auto consider_corner = [&](int corner, int triangle) {
    const double distance = angular_distance(p, row(K_, corner));
    if (best && distance >= best->distance) return;
    best = BoundaryFeature{{corner, -1}, {1.0, 0.0}, triangle, distance, row(K_, corner)};
  };
  for (const auto& [ia, ib, t] : boundary_) {
    const Vector3d a = row(K_, ia), b = row(K_, ib);
    const Vector3d normal = a.cross(b).normalized();
    const double off_plane = p.dot(normal);
    const Vector3d in_plane = p - off_plane * normal;
    const double in_plane_norm = in_plane.norm();
    // The nearest point of the great circle is p's projection q; it is the nearest point of
    // the arc when it lies strictly between a and b, else the nearer endpoint is. (At the
    // circle's poles every point of it is as near; the endpoints will do.) The corners go
    // first and the edge must be strictly nearer, so that a point on a corner gets the
    // corner even when rounding puts its projection a hair inside the arc.
    consider_corner(ia, t);
    consider_corner(ib, t);
    if (in_plane_norm > 0.0) {
      const Vector3d q = in_plane / in_plane_norm;
      if (a.cross(q).dot(normal) > 0.0 && q.cross(b).dot(normal) > 0.0) {
        const double distance = std::atan2(std::abs(off_plane), in_plane_norm);
        if (!best || distance < best->distance) {
          // Coordinates of q in the owner triangle, with its corners in any order: look
          // the two edge corners up by position.
          const Vector3d coordinates =
              spherical_barycentric(q, row(K_, T_(t, 0)), row(K_, T_(t, 1)), row(K_, T_(t, 2)));
          double wa = 0.0, wb = 0.0;
          for (int k = 0; k < 3; ++k) {
            if (T_(t, k) == ia) wa = std::max(coordinates[k], 0.0);
            if (T_(t, k) == ib) wb = std::max(coordinates[k], 0.0);
          }
          const double sum = wa + wb;
          if (sum > 0.0) {
            best = BoundaryFeature{{ia, ib}, {wa / sum, wb / sum}, t, distance, q};
          }
        }
      }
    }
  }
  return best;
}

}  // namespace facerelay
