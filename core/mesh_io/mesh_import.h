#pragma once
// A target mesh from any file Assimp reads (OBJ, PLY, glTF 2.0 / GLB, FBX, Collada, STL,
// 3DS, …), as the PolygonMesh and MeshAttributes every step of the method and the rig's
// drawable mesh take. OBJ goes through core's own reader (read_obj), which keeps the
// file's vertices in the file's order; Assimp's OBJ importer gives one vertex per face
// corner instead.
//
// What read_mesh makes of a file (Assimp's aiScene):
// - parts: one per mesh of the scene (for glTF, one per primitive; FBX and OBJ split
//   meshes by material), named after its material, or the mesh's name when the material
//   has none; meshes of the same name share a part;
// - vertex order (the order of the rig's vertices, and so of every frame the daemon
//   streams): the meshes in scene order (nodes depth first from the root, each node's
//   meshes in order, a mesh placed by two nodes twice), each mesh's vertices in its order,
//   positions moved by the node's transform; a vertex no face of its mesh uses is dropped.
//   Meshes with equal vertex arrays (glTF primitives that share their accessors, which
//   Assimp hands out as whole copies) are one array;
// - a GLB written by `facerelay-rig export` (rig_gltf.h) carries every vertex's stream
//   index (attribute `_STREAM_VERTEX`, read from the file itself: Assimp does not pass
//   it on): its vertices come back exactly, the seam copies joined onto their stream
//   vertices, nothing welded;
// - welding otherwise (MeshWeld::Position, the default): a vertex at exactly the position
//   of an earlier one of the same file is that vertex. glTF (and Assimp's PLY, FBX and
//   OBJ importers) split a vertex wherever its UV or normal differs (seams, hard edges,
//   material borders); the method needs the surface whole. Corner UVs stay per corner,
//   so seams still draw; a welded vertex's normal is the normalized mean of its copies'.
//   Distinct vertices that share a position are joined too (the ICT kit has such, mostly
//   where its parts meet): MeshWeld::None keeps the file's vertices;
// - faces as the file has them: triangles, quads and n-gons (no triangulation); points
//   and lines are not faces and are skipped;
// - units: --mesh-units when given (it wins), else the file's where the format states
//   one (glTF: metres, by its specification; FBX: the global settings' UnitScaleFactor,
//   centimetres per unit), else centimetres (the ICT kit's; OBJ and PLY state none).

#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>

#include "core/drawable_mesh.h"
#include "core/mesh.h"
#include "core/units.h"

namespace facerelay::mesh_io {

/// How read_mesh joins the vertices a file splits.
enum class MeshWeld {
  Position,  ///< vertices at exactly the same position are one (default)
  None,      ///< the file's vertices as they are
};

/// The options of read_mesh.
struct MeshReadOptions {
  std::optional<Units> units;          ///< --mesh-units: wins over the file's unit [none]
  MeshWeld weld = MeshWeld::Position;  ///< --mesh-weld [position]
  bool is_assimp_forced = false;       ///< read OBJ through Assimp too (tests) [false]
};

/// A mesh read by read_mesh, and where its unit came from.
struct MeshRead {
  PolygonMesh mesh;
  MeshAttributes attributes;  ///< corner UVs, normals, parts (empty fields: none)
  Units units = Units::Centimetres;
  std::string units_source;       ///< "--mesh-units", "the file (glTF: metres)", "the default …"
  bool is_unit_stated = false;    ///< the unit is the file's own (no --mesh-units, no default)
  std::string reader;             ///< "core OBJ reader" or "Assimp (<importer>)"
  std::size_t file_meshes = 0;    ///< meshes placed in the scene
  std::size_t file_vertices = 0;  ///< their vertices before dropping and welding
  std::size_t welded = 0;         ///< vertices joined onto an earlier one (weld, stream map)
  std::size_t skipped_faces = 0;  ///< points and lines
};

/// Reads `path` (see the file comment). Positions are in `MeshRead::units`; when the
/// file's unit is not mm, cm or m (an FBX in inches), positions are converted to cm.
/// \throw IoError when the file cannot be opened.
/// \throw InvalidInputError naming read_mesh, the file and why: Assimp's own error
///        string for a file it cannot read, an empty scene (no mesh), meshes without
///        faces.
MeshRead read_mesh(const std::filesystem::path& path, const MeshReadOptions& options = {});

/// The option's value as MeshWeld ("position" or "none"), empty for anything else.
std::optional<MeshWeld> parse_mesh_weld(const std::string& text);

}  // namespace facerelay::mesh_io
