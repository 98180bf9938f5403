#pragma once
// Triangle meshes built in code, shared by the tests and the benchmarks.

#include <map>
#include <tuple>
#include <utility>
#include <vector>

#include "core/mesh.h"
#include "core/mesh_topology.h"

namespace facerelay::test {

/// A triangle mesh: #V by 3 positions, #F by 3 corners.
struct TriangleMesh {
  Vertices V;
  Triangles F;
};

/// The cube [−1, 1]³ as n by n quads per face, each split into two triangles, wound
/// outward: 6 n² + 2 vertices.
inline TriangleMesh subdivided_cube(int n) {
  PolygonMesh cube;
  std::map<std::tuple<int, int, int>, int> index;
  std::vector<Eigen::RowVector3d> points;
  auto vertex = [&](int x, int y, int z) {
    auto key = std::make_tuple(x, y, z);
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    points.emplace_back(2.0 * x / n - 1, 2.0 * y / n - 1, 2.0 * z / n - 1);
    return index[key] = static_cast<int>(points.size()) - 1;
  };
  // Each face: a fixed axis at 0 or n, the other two spanning the grid, wound outward.
  for (int axis = 0; axis < 3; ++axis)
    for (int side : {0, n})
      for (int u = 0; u < n; ++u)
        for (int v = 0; v < n; ++v) {
          auto at = [&](int a, int b) {
            int c[3];
            c[axis] = side;
            c[(axis + 1) % 3] = a;
            c[(axis + 2) % 3] = b;
            return vertex(c[0], c[1], c[2]);
          };
          std::vector<int> quad{at(u, v), at(u + 1, v), at(u + 1, v + 1), at(u, v + 1)};
          if (side == 0) std::swap(quad[1], quad[3]);
          cube.add_face(quad);
        }
  cube.V.resize(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t i = 0; i < points.size(); ++i) cube.V.row(static_cast<Eigen::Index>(i)) = points[i];
  return {cube.V, triangulate(cube).F};
}

}  // namespace facerelay::test
