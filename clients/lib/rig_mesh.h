#pragma once
// A rig's drawable mesh from facerelayd (GetRigMesh, proto/facerelay.proto): the rest
// positions, triangles, normals, corner UVs and parts a renderer needs to draw the
// rig's vertex frames, decoded from their little-endian arrays into core's DrawableMesh.
//
//   const facerelay::client::RigMesh m = facerelay::client::get_rig_mesh(control, rig_id);
//   upload(m.rest_positions, m.mesh.triangles, m.mesh.corner_uvs);
//   for (const auto& part : m.mesh.parts) draw(part.first_triangle, part.triangle_count);

#include <cstdint>
#include <vector>

#include "clients/lib/client.h"
#include "core/drawable_mesh.h"
#include "core/units.h"
#include "proto/facerelay.pb.h"

namespace facerelay::client {

/// A GetRigMeshResult, decoded.
struct RigMesh {
  std::uint32_t rig_id = 0;
  /// The unit of the rest positions and of every vertex frame of the rig.
  Units units = Units::Centimetres;
  /// #V by 3 float32 rest positions, x y z per vertex.
  std::vector<float> rest_positions;
  /// #V, triangles (3 #T), normals (3 #V or none), corner UVs (6 #T or none), parts.
  DrawableMesh mesh;
};

/// Decodes `result`, checking every size and index (DrawableMesh::check).
/// \throw ProtocolError naming the field when an array's size does not fit its count,
///        an index is out of range, the parts do not cover the triangles or the unit is
///        unknown.
RigMesh decode_rig_mesh(const v1::GetRigMeshResult& result);

/// Asks the daemon for the drawable mesh of `rig_id` and decodes it. The reply is about
/// 12 #V + 36 #T bytes with UVs (2.2 MB for the ICT head), within the client's 64 MiB message
/// limit. \throw RequestError with NOT_FOUND for an unknown rig, FAILED_PRECONDITION for a rig
///        whose file holds no mesh (built before rig file version 5: rebuild it); as
///        Client::request otherwise; ProtocolError as decode_rig_mesh.
RigMesh get_rig_mesh(Client& client, std::uint32_t rig_id);

}  // namespace facerelay::client
