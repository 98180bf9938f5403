#pragma once
// A rig's rest mesh as glTF 2.0 (binary, GLB), for renderers that draw the meshes the
// daemon streams: `facerelay-rig export --gltf`.
//
// What the file holds (glTF 2.0 specification, sections 3.7 "Geometry" and 3.7.2.2
// "Morph Targets"):
// - one node, one mesh named after the rig; one primitive (triangles) per part of the
//   rig's drawable mesh, in order, each with a material named after the part; all
//   primitives share one vertex array;
// - POSITION in metres (the specification's unit), converted from the rig's unit;
//   NORMAL when the drawable mesh has normals; TEXCOORD_0 when it has UVs, as (u, 1 − v):
//   glTF's UV origin is the top-left corner, OBJ's the bottom-left;
// - vertex order: glTF vertex i is the stream's vertex i for i < #V, so a renderer writes
//   a frame's #V positions over the first #V vertices. A vertex whose corners carry
//   different UVs (a UV seam: glTF has one UV per vertex) gets one copy per further UV,
//   after the #V. The attribute `_STREAM_VERTEX` (FLOAT, scalar; exact below 2^24
//   vertices) gives every vertex's stream index (i for the first #V): a renderer copies
//   frame positions to the copies through it, and read_mesh (mesh_import.h) reads the
//   file back vertex for vertex through it;
// - the rig's example shapes (Rig::shapes), when it has them, as morph targets (POSITION
//   displacements in metres, copies included) with mesh weights 0 and their names in the
//   mesh's `extras.targetNames` (the convention Blender and three.js read).

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/drawable_mesh.h"
#include "core/example_shapes.h"
#include "core/rig.h"
#include "core/units.h"

namespace facerelay::mesh_io {

/// What rig_glb wrote.
struct RigGltfSummary {
  std::size_t stream_vertices = 0;  ///< #V, the rig's
  std::size_t seam_copies = 0;      ///< vertices after the #V (UV seams)
  std::size_t triangles = 0;
  std::size_t primitives = 0;  ///< one per part
  std::size_t morph_targets = 0;
  double metres_per_unit = 1.0;  ///< the factor applied to the rig's lengths
};

/// The GLB file of `rig`'s rest mesh (see the file comment).
/// \throw InvalidInputError naming rig_glb when the rig has no drawable mesh (a rig file
///        of version 4 or older, or a target without faces), or fails Rig::check.
std::vector<std::uint8_t> rig_glb(const Rig& rig, RigGltfSummary* summary = nullptr);

/// The GLB file of a mesh named `name`: `rest` 3·#V positions in `units`, its drawable
/// mesh, and its example shapes (deltas in `units`) when `shapes` is not null. rig_glb is
/// mesh_glb(rig.name, rig.rest, rig.units, *rig.mesh, rig.shapes).
/// 	hrow InvalidInputError naming mesh_glb when rest is not 3·#V, the mesh fails
///        DrawableMesh::check or has no triangles, or the shapes fail ExampleShapes::check.
std::vector<std::uint8_t> mesh_glb(const std::string& name, const std::vector<float>& rest,
                                   Units units, const DrawableMesh& mesh,
                                   const ExampleShapes* shapes = nullptr,
                                   RigGltfSummary* summary = nullptr);

}  // namespace facerelay::mesh_io
