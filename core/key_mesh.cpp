#include "core/key_mesh.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <numbers>
#include <numeric>
#include <string>
#include <utility>

#include "core/errors.h"
#include "core/spherical_barycentric.h"

namespace facerelay {
namespace {

using Eigen::Vector3d;
using Face = std::array<int, 3>;
using Edge = std::pair<int, int>;

Vector3d row(const Vertices& P, int i) { return P.row(i).transpose(); }

std::string format_angle(double radians) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g", radians);
  return text;
}

/// Which side of the plane through a, b, c the point p lies on: positive when p is on the
/// side the normal (b − a) × (c − a) points to. Differences first, so that the value keeps
/// its relative accuracy when the four points are close together.
double orient(const Vector3d& a, const Vector3d& b, const Vector3d& c, const Vector3d& p) {
  return (b - a).cross(c - a).dot(p - a);
}

double orient(const Vertices& P, const Face& f, int p) {
  return orient(row(P, f[0]), row(P, f[1]), row(P, f[2]), row(P, p));
}

/// Whether p lies beyond the plane of face f (sees it from outside the hull): more than
/// 1e-12 rad out of the plane, seen from the face's first corner. The margin makes a face
/// whose plane holds p up to rounding (cocircular points, e.g. five corners of the
/// icosahedron) count as unseen on every evaluation, so that the seen faces stay a disk.
bool is_beyond(const Vertices& P, const Face& f, int p) {
  const Vector3d a = row(P, f[0]);
  const Vector3d normal = (row(P, f[1]) - a).cross(row(P, f[2]) - a);
  const Vector3d to_p = row(P, p) - a;
  return normal.dot(to_p) > 1e-12 * normal.norm() * to_p.norm();
}

/// Checks the points: finite unit vectors, at least four, no two closer than `min_angle`.
void check_points(const char* function, const Vertices& P, double min_angle) {
  const std::string who = std::string(function) + ": ";
  if (P.rows() < 4) {
    throw InvalidInputError(who + std::to_string(P.rows()) +
                            " points; a triangulation of the sphere needs at least 4");
  }
  for (Eigen::Index i = 0; i < P.rows(); ++i) {
    const double norm = P.row(i).norm();
    if (!P.row(i).allFinite() || std::abs(norm - 1.0) > 1e-6) {
      throw InvalidInputError(who + "point " + std::to_string(i) +
                              " is not a finite unit vector (norm " + format_angle(norm) + ")");
    }
  }
  for (Eigen::Index i = 0; i < P.rows(); ++i) {
    for (Eigen::Index j = i + 1; j < P.rows(); ++j) {
      const double angle =
          angular_distance(row(P, static_cast<int>(i)), row(P, static_cast<int>(j)));
      if (angle < min_angle) {
        throw InvalidInputError(who + "points " + std::to_string(i) + " and " + std::to_string(j) +
                                " coincide on the sphere (" + format_angle(angle) +
                                " rad apart, minimum " + format_angle(min_angle) + ")");
      }
    }
  }
}

/// The first tetrahedron of the incremental hull: four points far from coplanar.
std::array<int, 4> initial_simplex(const char* function, const Vertices& P) {
  const auto n = static_cast<int>(P.rows());
  const auto argmax = [n](auto&& score) {
    int best = 0;
    double best_score = -1.0;
    for (int i = 0; i < n; ++i) {
      const double s = score(i);
      if (s > best_score) best_score = s, best = i;
    }
    return std::pair{best, best_score};
  };
  const int a = 0;
  const int b = argmax([&](int i) { return (row(P, i) - row(P, a)).norm(); }).first;
  const Vector3d ab = row(P, b) - row(P, a);
  const auto [c, c_score] = argmax([&](int i) { return ab.cross(row(P, i) - row(P, a)).norm(); });
  const int c_index = c;  // clang 14 cannot capture a structured binding (a C++20 feature)
  const auto [d, d_score] = argmax(
      [&](int i) { return std::abs(orient(row(P, a), row(P, b), row(P, c_index), row(P, i))); });
  // All points on one circle of the sphere (coplanar): the triangulation is not defined.
  if (!(c_score > 1e-12) || !(d_score > 1e-12)) {
    throw InvalidInputError(std::string(function) +
                            ": all points lie on one circle of the sphere (coplanar, largest "
                            "volume " +
                            format_angle(d_score) + "); no triangulation");
  }
  return {a, b, c, d};
}

double signed_area(const Vertices& K, const Face& f) {
  return spherical_triangle_area(row(K, f[0]), row(K, f[1]), row(K, f[2]));
}

/// The mouth's triangles as a strip between the lips (see automatic_key_mesh): the two lips
/// as chains from corner to corner, each sorted along the arc between the corners, joined
/// by walking both chains from one corner to the other and always closing the next
/// triangle across the shorter diagonal. Every triangle turned counter-clockwise.
std::vector<Face> lip_strip(const Vertices& K, const MouthMarkers& mouth) {
  const int right = mouth.corners[0], left = mouth.corners[1];
  const Vector3d across = row(K, left) - row(K, right);
  const auto chain = [&](std::vector<int> lip) {
    std::sort(lip.begin(), lip.end(),
              [&](int a, int b) { return row(K, a).dot(across) < row(K, b).dot(across); });
    lip.insert(lip.begin(), right);
    lip.push_back(left);
    return lip;
  };
  const std::vector<int> u = chain(mouth.upper_lip), l = chain(mouth.lower_lip);
  const std::size_t m = u.size() - 1, n = l.size() - 1;  // the last index of each chain
  std::vector<Face> strip;
  const auto add = [&](int a, int b, int c) {
    Face f{a, b, c};
    if (signed_area(K, f) < 0.0) std::swap(f[1], f[2]);
    strip.push_back(f);
  };
  add(right, u[1], l[1]);
  std::size_t i = 1, j = 1;
  while (i < m - 1 || j < n - 1) {
    const bool advance_upper =
        j == n - 1 || (i < m - 1 && angular_distance(row(K, u[i + 1]), row(K, l[j])) <
                                        angular_distance(row(K, l[j + 1]), row(K, u[i])));
    if (advance_upper) {
      add(u[i], u[i + 1], l[j]);
      ++i;
    } else {
      add(l[j], l[j + 1], u[i]);
      ++j;
    }
  }
  add(u[m - 1], l[n - 1], left);
  return strip;
}

/// Replaces the triangles between the lips (all three corners mouth markers) by
/// lip_strip when they tile the same polygon, the lip contour; otherwise leaves them.
void use_lip_strip(const Vertices& K, const MouthMarkers& mouth,
                   const std::vector<std::uint8_t>& role, std::vector<Face>& faces) {
  if (mouth.corners.size() != 2 || mouth.upper_lip.empty() || mouth.lower_lip.empty()) return;
  std::vector<Face> others, between;
  for (const Face& f : faces) {
    const bool is_mouth = role[static_cast<std::size_t>(f[0])] &&
                          role[static_cast<std::size_t>(f[1])] &&
                          role[static_cast<std::size_t>(f[2])];
    (is_mouth ? between : others).push_back(f);
  }
  const std::vector<Face> strip = lip_strip(K, mouth);
  // The same region: the same area, every triangle counter-clockwise, and with the
  // others every directed edge used once (the strip's outline is the gap's outline).
  double between_area = 0.0, strip_area = 0.0;
  for (const Face& f : between) between_area += signed_area(K, f);
  for (const Face& f : strip) {
    const double area = signed_area(K, f);
    if (!(area > 0.0)) return;
    strip_area += area;
  }
  if (std::abs(strip_area - between_area) > 1e-9 * between_area) return;
  std::map<Edge, int> uses;
  const std::array<const std::vector<Face>*, 2> lists{&others, &strip};
  for (const std::vector<Face>* list : lists) {
    for (const Face& f : *list) {
      for (int j = 0; j < 3; ++j) {
        if (++uses[{f[j], f[(j + 1) % 3]}] > 1) return;
      }
    }
  }
  faces = std::move(others);
  faces.insert(faces.end(), strip.begin(), strip.end());
}

}  // namespace

SphericalCircle spherical_circumcircle(const Vector3d& a, const Vector3d& b, const Vector3d& c) {
  const Vector3d normal = (b - a).cross(c - a);
  const double length = normal.norm();
  if (!(length > 0.0) || !std::isfinite(length)) {
    throw InvalidInputError("spherical_circumcircle: degenerate triangle (corners collinear)");
  }
  SphericalCircle circle;
  circle.centre = normal / length;
  circle.radius = angular_distance(circle.centre, a);
  return circle;
}

Triangles spherical_delaunay(const Vertices& P, const SphericalDelaunayOptions& options) {
  const char* function = "spherical_delaunay";
  check_points(function, P, options.min_angle);
  const auto n = static_cast<int>(P.rows());

  // Beneath-beyond: the hull of the first four points, then one point at a time, the
  // faces it sees replaced by a cone from the point to their horizon.
  const std::array<int, 4> s = initial_simplex(function, P);
  std::vector<Face> faces;
  for (int k = 0; k < 4; ++k) {
    Face f{s[static_cast<std::size_t>(k)], s[static_cast<std::size_t>((k + 1) % 4)],
           s[static_cast<std::size_t>((k + 2) % 4)]};
    if (orient(P, f, s[static_cast<std::size_t>((k + 3) % 4)]) > 0.0) std::swap(f[1], f[2]);
    faces.push_back(f);
  }
  std::vector<std::uint8_t> used(static_cast<std::size_t>(n), 0);
  for (const int v : s) used[static_cast<std::size_t>(v)] = 1;

  for (int p = 0; p < n; ++p) {
    if (used[static_cast<std::size_t>(p)]) continue;
    used[static_cast<std::size_t>(p)] = 1;
    // A point of the sphere lies strictly outside the hull of the others, so it sees at
    // least one face. A face whose plane holds p (cocircular points), or nearly so, is not
    // seen: the hull keeps a flat pair there, one of the valid Delaunay triangulations.
    std::vector<std::uint8_t> visible(faces.size(), 0);
    std::map<Edge, std::size_t> owner;  // directed edge -> face
    bool sees_any = false;
    for (std::size_t f = 0; f < faces.size(); ++f) {
      visible[f] = is_beyond(P, faces[f], p);
      sees_any = sees_any || visible[f];
      for (int j = 0; j < 3; ++j) owner[{faces[f][j], faces[f][(j + 1) % 3]}] = f;
    }
    if (!sees_any) {
      throw SolverError(std::string(function) + ": point " + std::to_string(p) +
                        " sees no face of the hull (numerically inside; nearly coincident "
                        "with another point?)");
    }
    std::vector<Edge> horizon;
    std::vector<Face> kept;
    for (std::size_t f = 0; f < faces.size(); ++f) {
      if (!visible[f]) {
        kept.push_back(faces[f]);
        continue;
      }
      for (int j = 0; j < 3; ++j) {
        const int u = faces[f][j], v = faces[f][(j + 1) % 3];
        if (!visible[owner.at({v, u})]) horizon.emplace_back(u, v);
      }
    }
    // The seen faces must form a disk: its horizon one simple loop.
    std::map<int, int> next;
    for (const auto& [u, v] : horizon) {
      if (!next.emplace(u, v).second) {
        throw SolverError(std::string(function) + ": the faces point " + std::to_string(p) +
                          " sees do not form a disk (vertex " + std::to_string(u) +
                          " twice on the horizon); the points are too close to degenerate");
      }
    }
    std::size_t loop = 0;
    for (int u = horizon.front().first;;) {
      u = next.at(u);
      ++loop;
      if (u == horizon.front().first) break;
      if (loop > horizon.size()) break;
    }
    if (loop != horizon.size()) {
      throw SolverError(std::string(function) + ": the horizon of point " + std::to_string(p) +
                        " is not one loop; the points are too close to degenerate");
    }
    for (const auto& [u, v] : horizon) kept.push_back({u, v, p});
    faces = std::move(kept);
  }

  Triangles T(static_cast<Eigen::Index>(faces.size()), 3);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    for (int j = 0; j < 3; ++j) T(static_cast<Eigen::Index>(f), j) = faces[f][j];
  }
  return T;
}

Triangles automatic_key_mesh(const Vertices& K, const MouthMarkers& mouth,
                             const KeyMeshOptions& options) {
  const std::string who = "automatic_key_mesh: ";
  const Triangles hull = spherical_delaunay(K, options.delaunay);
  const auto n = static_cast<int>(K.rows());
  std::vector<std::uint8_t> role(static_cast<std::size_t>(n), 0);  // 1 upper, 2 lower, 4 corner
  const auto mark = [&](const std::vector<int>& list, std::uint8_t bit, const char* name) {
    for (const int k : list) {
      if (k < 0 || k >= n) {
        throw InvalidInputError(who + name + " marker " + std::to_string(k) + " is not below " +
                                std::to_string(n));
      }
      role[static_cast<std::size_t>(k)] |= bit;
    }
  };
  mark(mouth.upper_lip, 1, "upper_lip");
  mark(mouth.lower_lip, 2, "lower_lip");
  mark(mouth.corners, 4, "mouth corner");

  const auto count = static_cast<std::size_t>(hull.rows());
  std::vector<double> radius(count), fatness(count);
  std::vector<double> proper;  // circumradii of the triangles smaller than a hemisphere
  constexpr double kEquilateral = 1.299038105676658;  // 3√3/4: area / r² of a flat equilateral
  for (std::size_t t = 0; t < count; ++t) {
    const auto f = static_cast<Eigen::Index>(t);
    const Vector3d a = row(K, hull(f, 0)), b = row(K, hull(f, 1)), c = row(K, hull(f, 2));
    radius[t] = spherical_circumcircle(a, b, c).radius;
    fatness[t] = spherical_triangle_area(a, b, c) / (kEquilateral * radius[t] * radius[t]);
    if (radius[t] < std::numbers::pi / 2) proper.push_back(radius[t]);
  }
  if (proper.empty()) throw SolverError(who + "no Delaunay triangle is smaller than a hemisphere");
  std::nth_element(proper.begin(), proper.begin() + static_cast<std::ptrdiff_t>(proper.size() / 2),
                   proper.end());
  const double median = proper[proper.size() / 2];
  const double big = options.max_circumradius_ratio * median;

  // The back of the head: a flood from the largest empty cap across the hull's edges,
  // through the triangles that are big or slivers.
  std::map<Edge, std::size_t> owner;
  for (std::size_t t = 0; t < count; ++t) {
    for (int j = 0; j < 3; ++j) {
      owner[{hull(static_cast<Eigen::Index>(t), j),
             hull(static_cast<Eigen::Index>(t), (j + 1) % 3)}] = t;
    }
  }
  std::vector<std::uint8_t> dropped(count, 0);
  std::vector<std::size_t> front;
  const auto drop = [&](std::size_t t) {
    if (!dropped[t]) dropped[t] = 1, front.push_back(t);
  };
  drop(static_cast<std::size_t>(std::max_element(radius.begin(), radius.end()) - radius.begin()));
  for (std::size_t t = 0; t < count; ++t) {
    if (radius[t] >= std::numbers::pi / 2) drop(t);
  }
  while (!front.empty()) {
    const std::size_t t = front.back();
    front.pop_back();
    for (int j = 0; j < 3; ++j) {
      const auto f = static_cast<Eigen::Index>(t);
      const std::size_t u = owner.at({hull(f, (j + 1) % 3), hull(f, j)});
      if (radius[u] > big || fatness[u] < options.min_fatness) drop(u);
    }
  }

  // Across the mouth: both lips and a marker off the mouth.
  for (std::size_t t = 0; t < count; ++t) {
    std::uint8_t roles = 0;
    bool off_mouth = false;
    for (int j = 0; j < 3; ++j) {
      const std::uint8_t r = role[static_cast<std::size_t>(hull(static_cast<Eigen::Index>(t), j))];
      roles |= r;
      off_mouth = off_mouth || r == 0;
    }
    if ((roles & 1) && (roles & 2) && off_mouth) dropped[t] = 1;
  }

  std::vector<Face> faces;
  for (std::size_t t = 0; t < count; ++t) {
    const auto f = static_cast<Eigen::Index>(t);
    if (!dropped[t]) faces.push_back({hull(f, 0), hull(f, 1), hull(f, 2)});
  }
  if (faces.empty()) throw SolverError(who + "pruning left no triangle of the face");
  use_lip_strip(K, mouth, role, faces);
  Triangles T(static_cast<Eigen::Index>(faces.size()), 3);
  for (std::size_t t = 0; t < faces.size(); ++t) {
    for (int j = 0; j < 3; ++j) T(static_cast<Eigen::Index>(t), j) = faces[t][j];
  }
  return T;
}

Triangles automatic_key_mesh(const Vertices& K, const MarkerLayout& layout,
                             const KeyMeshOptions& options) {
  if (K.rows() != static_cast<Eigen::Index>(layout.markers.size())) {
    throw InvalidInputError("automatic_key_mesh: " + std::to_string(K.rows()) +
                            " key points for layout '" + layout.name + "' of " +
                            std::to_string(layout.markers.size()) + " markers");
  }
  MouthMarkers mouth;
  mouth.upper_lip = layout.indices(layout.upper_lip);
  mouth.lower_lip = layout.indices(layout.lower_lip);
  for (const std::string& corner : layout.mouth_corners) {
    if (corner.empty()) continue;
    const int k = layout.marker_index(corner);
    if (k < 0) {
      throw InvalidInputError("automatic_key_mesh: mouth corner '" + corner +
                              "' is not a marker of layout '" + layout.name + "'");
    }
    mouth.corners.push_back(k);
  }
  return automatic_key_mesh(K, mouth, options);
}

std::vector<std::array<std::string, 3>> key_triangle_names(const MarkerLayout& layout,
                                                           const Triangles& T) {
  std::vector<std::array<std::string, 3>> names;
  for (Eigen::Index t = 0; t < T.rows(); ++t) {
    std::array<std::string, 3> triangle;
    for (int j = 0; j < 3; ++j) {
      const int k = T(t, j);
      if (k < 0 || k >= static_cast<int>(layout.markers.size())) {
        throw InvalidInputError("key_triangle_names: triangle " + std::to_string(t) + " names " +
                                std::to_string(k) + ", not a marker of layout '" + layout.name +
                                "'");
      }
      triangle[static_cast<std::size_t>(j)] = layout.markers[static_cast<std::size_t>(k)].name;
    }
    names.push_back(triangle);
  }
  return names;
}

}  // namespace facerelay
