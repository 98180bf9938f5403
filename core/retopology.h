#pragma once
// The same surface in another topology, for experiments and tests (issue 12): a mesh
// triangulated, a seeded fraction of its triangles split in three at their centroids,
// and its vertices renumbered. Every input vertex is kept at its place, so a layout on
// the input maps onto the result exactly through `new_vertex`.

#include <cstdint>
#include <vector>

#include "core/drawable_mesh.h"
#include "core/mesh.h"

namespace facerelay {

struct RetopologyOptions {
  /// Fraction of the triangles split 1-to-3 at their centroid, in [0, 1].
  double split_fraction = 0.4;
  /// Renumber the vertices by a seeded random permutation (else keep the input's order,
  /// with the centroids after the input's vertices).
  bool shuffle_vertices = true;
  /// Seed of the choice of triangles and of the permutation.
  std::uint64_t seed = 1;
};

struct Retopology {
  PolygonMesh mesh;              ///< triangles only; positions in the input's units
  std::vector<int> new_vertex;   ///< #V_input: where each input vertex went
  std::vector<int> source_face;  ///< #F: the input face each triangle comes from (for its part)
  int added_vertices = 0;        ///< centroids added (one per split triangle)
};

/// Triangulates `mesh` (triangulate()), splits `options.split_fraction` of its
/// triangles, chosen at random, into three around a new vertex at the centroid (winding
/// kept), and renumbers the vertices. Vertices used by no face are kept.
/// \throw InvalidInputError when split_fraction is outside [0, 1] or not finite.
Retopology retopologize(const PolygonMesh& mesh, const RetopologyOptions& options = {});

/// The same surface four times as finely: every triangle of triangulate(mesh) split into
/// four at its edges' midpoints (each edge's midpoint shared by its two triangles, so the
/// result is as closed, manifold and oriented as the input). The input's vertices keep
/// their indices (`new_vertex` is the identity); the midpoints follow. The triangles keep
/// their shapes (no slivers, unlike repeated centroid splits): a dense head from a coarse
/// one, e.g. the ICT head's 26,719 vertices to 105,180.
Retopology subdivide_midpoints(const PolygonMesh& mesh);

/// `attributes`' parts carried over to a retopologized mesh through its source_face (UVs
/// and normals are not carried: empty). Without parts, empty attributes.
MeshAttributes carried_parts(const MeshAttributes& attributes, const Retopology& retopology);

}  // namespace facerelay
