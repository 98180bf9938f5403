#pragma once
// Wavefront OBJ meshes, read with tinyobjloader and written by hand.

#include <filesystem>

#include "core/mesh.h"

namespace facerelay {

/// Reads an OBJ file: vertex positions in file order and every face as the file gives
/// it (triangles, quads, n-gons; 1-based and negative indices resolved). Texture
/// coordinates, normals, groups and materials are not kept. A file with vertex lines
/// only gives a mesh with no faces.
/// \throw IoError when the file cannot be read.
/// Positions are correctly rounded (std::from_chars), so read_obj(write_obj(m)) gives
/// back m's positions bit for bit. Faces may have at most 255 corners.
/// \throw InvalidInputError naming the file and line when it is malformed (a face
///        index out of range, a face with fewer than three corners, no vertices).
PolygonMesh read_obj(const std::filesystem::path& path);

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

}  // namespace facerelay
