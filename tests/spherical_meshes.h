#pragma once
// Small meshes on the unit sphere built in code, for the tests of the spherical steps:
// the octahedron, the icosahedron, subdivided icospheres and caps cut out of them.

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <random>
#include <utility>
#include <vector>

#include "core/mesh.h"

namespace facerelay::test {

struct SphereMesh {
  Vertices V;   ///< unit vectors
  Triangles F;  ///< counter-clockwise seen from outside
};

/// Turns every triangle counter-clockwise seen from outside (det(a, b, c) > 0).
inline void orient_outward(SphereMesh& mesh) {
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    const Eigen::Vector3d a = mesh.V.row(mesh.F(f, 0)), b = mesh.V.row(mesh.F(f, 1)),
                          c = mesh.V.row(mesh.F(f, 2));
    if (a.dot(b.cross(c)) < 0.0) std::swap(mesh.F(f, 1), mesh.F(f, 2));
  }
}

/// The octahedron with corners ±x, ±y, ±z: every edge lies exactly in a coordinate plane.
inline SphereMesh octahedron() {
  SphereMesh mesh;
  mesh.V.resize(6, 3);
  mesh.V << 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1;
  mesh.F.resize(8, 3);
  int f = 0;
  for (int x : {0, 1})
    for (int y : {2, 3})
      for (int z : {4, 5}) mesh.F.row(f++) << x, y, z;
  orient_outward(mesh);
  return mesh;
}

/// The regular icosahedron (12 corners, 20 triangles).
inline SphereMesh icosahedron() {
  const double phi = (1.0 + std::sqrt(5.0)) / 2.0;
  SphereMesh mesh;
  mesh.V.resize(12, 3);
  mesh.V << -1, phi, 0, 1, phi, 0, -1, -phi, 0, 1, -phi, 0, 0, -1, phi, 0, 1, phi, 0, -1, -phi, 0,
      1, -phi, phi, 0, -1, phi, 0, 1, -phi, 0, -1, -phi, 0, 1;
  mesh.V.rowwise().normalize();
  mesh.F.resize(20, 3);
  mesh.F << 0, 11, 5, 0, 5, 1, 0, 1, 7, 0, 7, 10, 0, 10, 11, 1, 5, 9, 5, 11, 4, 11, 10, 2, 10, 7, 6,
      7, 1, 8, 3, 9, 4, 3, 4, 2, 3, 2, 6, 3, 6, 8, 3, 8, 9, 4, 9, 5, 2, 4, 11, 6, 2, 10, 8, 6, 7, 9,
      8, 1;
  orient_outward(mesh);
  return mesh;
}

/// Each triangle split into four at its normalized edge midpoints, `levels` times.
inline SphereMesh subdivided(SphereMesh mesh, int levels) {
  for (int level = 0; level < levels; ++level) {
    std::vector<Eigen::Vector3d> points;
    for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) points.emplace_back(mesh.V.row(i));
    std::map<std::pair<int, int>, int> midpoint;
    const auto middle = [&](int a, int b) {
      const std::pair<int, int> key{std::min(a, b), std::max(a, b)};
      if (auto it = midpoint.find(key); it != midpoint.end()) return it->second;
      points.push_back(
          (points[static_cast<std::size_t>(a)] + points[static_cast<std::size_t>(b)]).normalized());
      return midpoint[key] = static_cast<int>(points.size()) - 1;
    };
    Triangles F(mesh.F.rows() * 4, 3);
    for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
      const int a = mesh.F(f, 0), b = mesh.F(f, 1), c = mesh.F(f, 2);
      const int ab = middle(a, b), bc = middle(b, c), ca = middle(c, a);
      F.row(4 * f) << a, ab, ca;
      F.row(4 * f + 1) << ab, b, bc;
      F.row(4 * f + 2) << ca, bc, c;
      F.row(4 * f + 3) << ab, bc, ca;
    }
    mesh.V.resize(static_cast<Eigen::Index>(points.size()), 3);
    for (std::size_t i = 0; i < points.size(); ++i) {
      mesh.V.row(static_cast<Eigen::Index>(i)) = points[i].transpose();
    }
    mesh.F = F;
  }
  return mesh;
}

/// The `count` triangles of `mesh` whose centroids are nearest to `direction`, with the
/// vertices they use (renumbered in order of first use): a disk-like partial mesh.
inline SphereMesh cap(const SphereMesh& mesh, const Eigen::Vector3d& direction, int count) {
  std::vector<int> order(static_cast<std::size_t>(mesh.F.rows()));
  std::iota(order.begin(), order.end(), 0);
  const auto closeness = [&](int f) {
    const Eigen::Vector3d centroid =
        mesh.V.row(mesh.F(f, 0)) + mesh.V.row(mesh.F(f, 1)) + mesh.V.row(mesh.F(f, 2));
    return centroid.normalized().dot(direction.normalized());
  };
  std::stable_sort(order.begin(), order.end(),
                   [&](int f, int g) { return closeness(f) > closeness(g); });
  SphereMesh part;
  std::map<int, int> renumbered;
  std::vector<int> used;
  part.F.resize(count, 3);
  for (int k = 0; k < count; ++k) {
    for (int j = 0; j < 3; ++j) {
      const int v = mesh.F(order[static_cast<std::size_t>(k)], j);
      auto [it, is_new] = renumbered.emplace(v, static_cast<int>(used.size()));
      if (is_new) used.push_back(v);
      part.F(k, j) = it->second;
    }
  }
  part.V.resize(static_cast<Eigen::Index>(used.size()), 3);
  for (std::size_t i = 0; i < used.size(); ++i) {
    part.V.row(static_cast<Eigen::Index>(i)) = mesh.V.row(used[i]);
  }
  return part;
}

/// A uniformly distributed random unit vector.
inline Eigen::Vector3d random_unit_vector(std::mt19937_64& rng) {
  std::normal_distribution<double> normal;
  Eigen::Vector3d v;
  do {
    v = {normal(rng), normal(rng), normal(rng)};
  } while (v.norm() < 1e-6);
  return v.normalized();
}

}  // namespace facerelay::test
