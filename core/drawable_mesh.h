#pragma once
// A rig's drawable mesh: the target mesh's faces as triangles any renderer takes, with
// the normals, texture coordinates and material parts the source file had. The rest
// positions are the rig's own (Rig::rest); this holds the topology and the attributes.
// Served to clients by the daemon's GetRigMesh (proto/facerelay.proto), stored in the rig
// file (rig_file.h, section DMSH).

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace facerelay {

/// What a mesh file says about drawing its faces, beside a PolygonMesh's positions and
/// faces (read_obj_attributes, obj.h). Every field may be empty: the file had none.
struct MeshAttributes {
  /// 2 per corner of PolygonMesh::corners (u, v), or empty when a corner had none.
  std::vector<float> corner_uvs;
  /// 3 per vertex, unit length, or empty when a corner had none.
  std::vector<float> normals;
  /// The distinct material (or group) names, in order of first use.
  std::vector<std::string> part_names;
  /// #F indices into part_names, or empty when the file names no material or group.
  std::vector<std::uint32_t> face_parts;
};

/// A named range of consecutive triangles (as MeshPart in the protocol).
struct DrawablePart {
  std::string name;
  std::uint32_t first_triangle = 0;
  std::uint32_t triangle_count = 0;

  friend bool operator==(const DrawablePart&, const DrawablePart&) = default;
};

/// A triangle mesh of #V vertices and #T triangles, in the source mesh's face order.
struct DrawableMesh {
  std::uint32_t vertex_count = 0;        ///< #V, the rig's
  std::vector<std::uint32_t> triangles;  ///< 3·#T vertex indices, CCW as in the file
  std::vector<float> normals;            ///< 3·#V unit normals, or empty
  std::vector<float> corner_uvs;         ///< 6·#T: (u, v) per triangle corner, or empty
  /// Consecutive ranges covering triangles 0 … #T−1 in order: one per run of faces of
  /// the same material in the file (a name repeats when the file interleaves
  /// materials); one part named "" when the file had none.
  std::vector<DrawablePart> parts;

  std::size_t triangle_count() const { return triangles.size() / 3; }
  /// Checks sizes and ranges: triangles a multiple of 3 with every index below #V,
  /// normals 0 or 3·#V finite values, corner_uvs 0 or 6·#T finite values, parts
  /// consecutive from 0 covering every triangle.
  /// \throw InvalidInputError naming `what` and the broken field.
  void check(const std::string& what) const;

  friend bool operator==(const DrawableMesh&, const DrawableMesh&) = default;
};

/// Triangulates `mesh`: each face (c0, c1, …, c(n−1)) becomes the fan (c0, ci, ci+1) for
/// i = 1 … n−2, faces in order, so #T = Σ_f (n_f − 2) and the winding is the file's.
/// Corner UVs follow their corners; normals are copied; parts are the runs of equal
/// `attributes.face_parts` (one part "" when it is empty).
/// \pre mesh's indices are below #V (read_obj checks them)
/// \throw InvalidInputError naming drawable_mesh when the attributes do not fit the mesh
///        (corner_uvs not 2 per corner, normals not 3 per vertex, face_parts not one per
///        face or naming a part outside part_names), or the mesh has more than 2^32 − 1
///        triangles.
DrawableMesh drawable_mesh(const PolygonMesh& mesh, const MeshAttributes& attributes = {});

/// One line for tools: "52 766 triangles, UVs yes, normals no, 12 parts: M_Face 18 000,
/// M_Teeth 2 000, …" (at most `max_parts` parts named, then how many more).
std::string drawable_mesh_summary(const DrawableMesh& mesh, std::size_t max_parts = 12);

}  // namespace facerelay
