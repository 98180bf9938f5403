#include "core/retopology.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <random>
#include <string>
#include <unordered_map>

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

Retopology subdivide_midpoints(const PolygonMesh& mesh) {
  const Triangulation triangulation = triangulate(mesh);
  const Triangles& F = triangulation.F;
  const auto input_count = static_cast<int>(mesh.vertex_count());
  std::unordered_map<std::uint64_t, int> midpoint;  // edge (low, high) -> its vertex
  std::vector<Eigen::RowVector3d> added;
  const auto middle = [&](int a, int b) {
    const auto low = static_cast<std::uint64_t>(std::min(a, b));
    const auto high = static_cast<std::uint64_t>(std::max(a, b));
    const auto [it, is_new] =
        midpoint.try_emplace(low << 32 | high, input_count + static_cast<int>(added.size()));
    if (is_new) added.push_back(0.5 * (mesh.V.row(a) + mesh.V.row(b)));
    return it->second;
  };
  Retopology result;
  for (Eigen::Index t = 0; t < F.rows(); ++t) {
    const int a = F(t, 0), b = F(t, 1), c = F(t, 2);
    const int ab = middle(a, b), bc = middle(b, c), ca = middle(c, a);
    for (const std::array<int, 3>& corners :
         {std::array<int, 3>{a, ab, ca}, std::array<int, 3>{ab, b, bc},
          std::array<int, 3>{ca, bc, c}, std::array<int, 3>{ab, bc, ca}}) {
      result.mesh.add_face(corners);
      result.source_face.push_back(triangulation.source_face[static_cast<std::size_t>(t)]);
    }
  }
  result.mesh.V.resize(input_count + static_cast<Eigen::Index>(added.size()), 3);
  result.mesh.V.topRows(input_count) = mesh.V;
  for (std::size_t i = 0; i < added.size(); ++i)
    result.mesh.V.row(input_count + static_cast<Eigen::Index>(i)) = added[i];
  result.new_vertex.resize(static_cast<std::size_t>(input_count));
  std::iota(result.new_vertex.begin(), result.new_vertex.end(), 0);
  result.added_vertices = static_cast<int>(added.size());
  return result;
}

MeshAttributes carried_parts(const MeshAttributes& attributes, const Retopology& retopology) {
  MeshAttributes carried;
  if (attributes.face_parts.empty()) return carried;
  carried.part_names = attributes.part_names;
  for (const int f : retopology.source_face)
    carried.face_parts.push_back(attributes.face_parts[static_cast<std::size_t>(f)]);
  return carried;
}

}  // namespace facerelay
