#include "core/retopology.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <random>
#include <string>

#include "core/errors.h"
#include "core/mesh_topology.h"

namespace facerelay {

Retopology retopologize(const PolygonMesh& mesh, const RetopologyOptions& options) {
  if (!(options.split_fraction >= 0.0 && options.split_fraction <= 1.0)) {
    throw InvalidInputError("retopologize: split_fraction " +
                            std::to_string(options.split_fraction) + " is not in [0, 1]");
  }
  const Triangulation triangulation = triangulate(mesh);
  const Triangles& F = triangulation.F;
  const auto triangle_count = static_cast<std::size_t>(F.rows());
  std::mt19937_64 random(options.seed);

  // Which triangles are split: a seeded sample of exactly round(fraction · #T).
  std::vector<std::size_t> order(triangle_count);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::shuffle(order.begin(), order.end(), random);
  const auto split_count = static_cast<std::size_t>(
      std::llround(options.split_fraction * static_cast<double>(triangle_count)));
  std::vector<std::uint8_t> is_split(triangle_count, 0);
  for (std::size_t i = 0; i < split_count; ++i) is_split[order[i]] = 1;

  // Positions in the old numbering first: the input's vertices, then the centroids.
  const auto input_count = static_cast<Eigen::Index>(mesh.vertex_count());
  Vertices V(input_count + static_cast<Eigen::Index>(split_count), 3);
  V.topRows(input_count) = mesh.V;
  std::vector<std::array<int, 3>> triangles;
  triangles.reserve(triangle_count + 2 * split_count);
  std::vector<int> source;  // the input face of each triangle
  source.reserve(triangle_count + 2 * split_count);
  Eigen::Index next = input_count;
  for (std::size_t t = 0; t < triangle_count; ++t) {
    const auto row = static_cast<Eigen::Index>(t);
    const int a = F(row, 0), b = F(row, 1), c = F(row, 2);
    if (!is_split[t]) {
      triangles.push_back({a, b, c});
      source.push_back(triangulation.source_face[t]);
      continue;
    }
    V.row(next) = (mesh.V.row(a) + mesh.V.row(b) + mesh.V.row(c)) / 3.0;
    const int m = static_cast<int>(next++);
    triangles.push_back({a, b, m});
    triangles.push_back({b, c, m});
    triangles.push_back({c, a, m});
    source.insert(source.end(), 3, triangulation.source_face[t]);
  }

  // The renumbering: new index of each old-numbering vertex.
  std::vector<int> renumber(static_cast<std::size_t>(V.rows()));
  std::iota(renumber.begin(), renumber.end(), 0);
  if (options.shuffle_vertices) std::shuffle(renumber.begin(), renumber.end(), random);

  Retopology result;
  result.added_vertices = static_cast<int>(split_count);
  result.mesh.V.resize(V.rows(), 3);
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    result.mesh.V.row(renumber[static_cast<std::size_t>(v)]) = V.row(v);
  for (const std::array<int, 3>& t : triangles) {
    const int corners[3] = {renumber[static_cast<std::size_t>(t[0])],
                            renumber[static_cast<std::size_t>(t[1])],
                            renumber[static_cast<std::size_t>(t[2])]};
    result.mesh.add_face(corners);
  }
  result.source_face = std::move(source);
  result.new_vertex.assign(renumber.begin(), renumber.begin() + input_count);
  return result;
}

}  // namespace facerelay
