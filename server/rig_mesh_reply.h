#pragma once
// get_rig_mesh (proto/facerelay.proto, GetRigMeshRequest): a rig's drawable mesh for any
// renderer, its rest positions from the rig's RemapStage and its triangles, normals,
// corner UVs and parts from the rig file (RemapStage::drawable_mesh).

#include <cstdint>
#include <span>

#include "core/drawable_mesh.h"
#include "core/units.h"
#include "proto/facerelay.pb.h"
#include "server/rig_registry.h"

namespace facerelay::server {

/// The GetRigMeshResult of a rig: `rest` (#V by 3) and `mesh` encoded as the proto says.
/// \pre rest.size() == 3 × mesh.vertex_count
v1::GetRigMeshResult rig_mesh_result(std::uint32_t rig_id, Units units, std::span<const float> rest,
                                     const DrawableMesh& mesh);

/// Answers `request` into `reply`: OK with the result; NOT_FOUND for an unknown rig;
/// FAILED_PRECONDITION, saying to rebuild the rig, for a rig whose file holds no drawable
/// mesh (rig files before version 5).
void rig_mesh_reply(const RigRegistry& rigs, const v1::GetRigMeshRequest& request,
                    v1::Reply& reply);

}  // namespace facerelay::server
