#pragma once
// Combinatorial structure of polygon and triangle meshes: triangulation, connected
// parts, boundary loops, one-ring adjacency, manifoldness, Euler characteristic and
// sub-meshes. The first step of preparing a rig's surface for the spherical
// parameterization (SPEC.md, "What real users bring": holes, quads, separate parts).

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace facerelay {

/// A triangle mesh made from a polygon mesh, with the face each triangle comes from.
struct Triangulation {
  Triangles F;                   ///< #T by 3 corners, in the source faces' winding
  std::vector<int> source_face;  ///< #T: index of the polygon each triangle came from
};

/// Splits every face into triangles with the face's own winding. A triangle is kept; a
/// quad is split along its shorter diagonal (3D length); an n-gon is cut by repeatedly
/// removing the corner whose closing diagonal is shortest (for a quad that is the same
/// rule), which keeps triangles well-shaped on the near-planar faces of scanned or
/// modelled meshes. No vertex is added.
/// \throw InvalidInputError naming the face when a corner index is out of range.
Triangulation triangulate(const PolygonMesh& mesh);

/// Connected parts of a mesh, by shared vertices.
struct ConnectedComponents {
  std::vector<int> component;  ///< #V: the part of every vertex, 0 … count − 1
  int count = 0;               ///< number of parts
};

/// Labels the connected parts: two vertices are in one part when a chain of faces joins
/// them. A vertex used by no face is a part of its own (a vertex-only mesh of n vertices
/// has n parts). Parts are numbered in the order of their lowest vertex index, so the
/// part holding vertex 0 is part 0.
ConnectedComponents connected_components(const PolygonMesh& mesh);
/// The same for a triangle mesh of `vertex_count` vertices.
ConnectedComponents connected_components(const Triangles& F, std::size_t vertex_count);

/// The boundary of a mesh as closed loops of vertex indices. A boundary edge is an edge
/// used by exactly one face. Each loop lists its vertices in the direction the faces
/// traverse their boundary edges (a loop `a, b, …` means some face has the edge a→b),
/// starting from its lowest vertex index; loops are ordered by that vertex. A closed
/// mesh gives no loops.
/// \pre Edge-manifold (every edge in at most two faces).
/// \throw InvalidInputError naming the edge when an edge is in more than two faces.
std::vector<std::vector<int>> boundary_loops(const PolygonMesh& mesh);
/// The same for a triangle mesh.
std::vector<std::vector<int>> boundary_loops(const Triangles& F);

/// One-ring neighbours in compressed-row form: the neighbours of vertex i are
/// `neighbours[offsets[i]] … neighbours[offsets[i + 1] - 1]`, ascending, each once.
struct VertexAdjacency {
  std::vector<int> offsets;     ///< #V + 1
  std::vector<int> neighbours;  ///< 2 #E: every edge seen from both ends

  std::size_t vertex_count() const { return offsets.size() - 1; }
  std::span<const int> of(std::size_t i) const {
    return {neighbours.data() + offsets[i], static_cast<std::size_t>(offsets[i + 1] - offsets[i])};
  }
};

/// Vertices joined by a face edge (for polygons, consecutive corners: a quad's diagonals
/// are not edges). A vertex used by no face has no neighbours.
VertexAdjacency vertex_adjacency(const PolygonMesh& mesh);
/// The same for a triangle mesh of `vertex_count` vertices.
VertexAdjacency vertex_adjacency(const Triangles& F, std::size_t vertex_count);

/// True when every edge is used by at most two faces, and by two faces only in opposite
/// directions (consistently oriented), and no face repeats a vertex.
bool is_edge_manifold(const PolygonMesh& mesh);
bool is_edge_manifold(const Triangles& F);

/// True when the mesh is edge-manifold (above) and every vertex's faces form a single
/// fan (a disk, or a half-disk at the boundary): no two surface sheets touch at a vertex.
bool is_manifold(const PolygonMesh& mesh);
bool is_manifold(const Triangles& F);

/// Throws when the mesh is not manifold (is_manifold above). `what` starts the message,
/// e.g. the calling function's name.
/// \throw InvalidInputError naming the first offending edge (its two vertices and the
///        number of faces using it, or that two faces traverse it the same way), the
///        first face with a repeated vertex, or the first vertex whose faces form more
///        than one fan.
void check_manifold(const PolygonMesh& mesh, const std::string& what);
void check_manifold(const Triangles& F, const std::string& what);

/// χ = V − E + F: V counts every vertex of the mesh (an unused vertex is a point, adding
/// one), E the distinct undirected face edges, F the faces. A closed genus-g surface has
/// 2 − 2g; each boundary loop lowers it by one (a disk has 1).
int euler_characteristic(const PolygonMesh& mesh);
/// The same for a triangle mesh of `vertex_count` vertices.
int euler_characteristic(const Triangles& F, std::size_t vertex_count);

/// Some faces of a mesh, with only the vertices they use, renumbered in increasing old
/// order, and the maps between the two numberings.
struct SubMesh {
  PolygonMesh mesh;              ///< the kept faces (same corner order) on the kept vertices
  std::vector<int> old_vertex;   ///< #V_new: the vertex of the source mesh
  std::vector<int> new_vertex;   ///< #V_old: the vertex of the sub-mesh, or −1 if dropped
  std::vector<int> old_face;     ///< #F_new: the face of the source mesh
};

/// The sub-mesh of the listed faces (kept in the listed order).
/// \throw InvalidInputError naming the face when an index is out of range.
SubMesh submesh(const PolygonMesh& mesh, std::span<const int> faces);

/// The faces of one connected part (see connected_components) as a sub-mesh. A part that
/// is a single unused vertex gives an empty sub-mesh.
/// \throw InvalidInputError when `component` is not below `components.count`.
SubMesh extract_part(const PolygonMesh& mesh, const ConnectedComponents& components,
                     int component);

}  // namespace facerelay
