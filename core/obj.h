#pragma once
// Wavefront OBJ meshes, read with tinyobjloader and written by hand.

#include <filesystem>

#include "core/drawable_mesh.h"
#include "core/mesh.h"

namespace facerelay {

/// Reads an OBJ file: vertex positions in file order and every face as the file gives
/// it (triangles, quads, n-gons; 1-based and negative indices resolved). A file with
/// vertex lines only gives a mesh with no faces.
/// `attributes`, when given, receives what the file says about drawing (MeshAttributes,
/// drawable_mesh.h): the (u, v) of every corner from its `vt` index (none when a corner
/// has no `vt`), per-vertex normals from the corners' `vn` indices (the normalized mean
/// of a vertex's corner normals, (0, 0, 0) for a vertex no face uses; none when a corner
/// has no `vn`), and each face's part: the name of the last `usemtl` before it, or of the
/// last `g` in a file without `usemtl` ("" for faces before the first one).
/// \throw IoError when the file cannot be read.
/// Positions are correctly rounded (std::from_chars), so read_obj(write_obj(m)) gives
/// back m's positions bit for bit. Faces may have at most 255 corners.
/// \throw InvalidInputError naming the file and line when it is malformed (a face
///        index out of range, a face with fewer than three corners, no vertices).
PolygonMesh read_obj(const std::filesystem::path& path, MeshAttributes* attributes = nullptr);

/// Reads only the vertex positions of an OBJ file (fast path for expression shapes):
/// #V by 3, file order, each coordinate the nearest double to its decimal text (the same
/// values read_obj gives). Any `f` lines are ignored.
/// \throw IoError when the file cannot be read.
/// \throw InvalidInputError naming the file and line for a `v` line without three
///        numbers, or naming the file when it has no vertices.
Vertices read_obj_vertices(const std::filesystem::path& path);

/// Writes `mesh` as OBJ, vertices in order with full double precision, faces 1-based.
/// \throw IoError when the file cannot be written.
void write_obj(const std::filesystem::path& path, const PolygonMesh& mesh);

/// Writes the triangles of `mesh` at positions `V` as OBJ: the vertices (full double
/// precision), a `vt` per triangle corner when the mesh has UVs, a `vn` per vertex when
/// it has normals, then each part as `usemtl <name>` (none for a part named "") and its
/// triangles `f v/vt/vn`, 1-based. read_obj(path, &attributes) gives the triangles, UVs,
/// normals and parts back (part names in first-use order).
/// \throw InvalidInputError when V has not mesh.vertex_count rows.
/// \throw IoError when the file cannot be written.
void write_obj(const std::filesystem::path& path, const Vertices& V, const DrawableMesh& mesh);

}  // namespace facerelay
