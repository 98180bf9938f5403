#include "server/rig_mesh_reply.h"

#include <string>

#include "proto/wire/length_unit.h"
#include "proto/wire/rig_mesh_encoding.h"

namespace facerelay::server {

v1::GetRigMeshResult rig_mesh_result(std::uint32_t rig_id, Units units, std::span<const float> rest,
                                     const DrawableMesh& mesh) {
  v1::GetRigMeshResult result;
  result.set_rig_id(rig_id);
  result.set_vertex_count(mesh.vertex_count);
  result.set_unit(wire::length_unit(units));
  result.set_rest_positions(wire::float32_bytes(rest));
  result.set_triangle_count(static_cast<std::uint32_t>(mesh.triangle_count()));
  result.set_triangles(wire::uint32_bytes(mesh.triangles));
  result.set_normals(wire::float32_bytes(mesh.normals));
  result.set_corner_uvs(wire::float32_bytes(mesh.corner_uvs));
  for (const DrawablePart& part : mesh.parts) {
    v1::MeshPart& out = *result.add_parts();
    out.set_name(part.name);
    out.set_first_triangle(part.first_triangle);
    out.set_triangle_count(part.triangle_count);
  }
  return result;
}

void rig_mesh_reply(const RigRegistry& rigs, const v1::GetRigMeshRequest& request,
                    v1::Reply& reply) {
  const std::shared_ptr<RigChannel> rig = rigs.find(request.rig_id());
  if (!rig) {
    reply.set_status(v1::STATUS_CODE_NOT_FOUND);
    reply.set_message("get_rig_mesh: no rig " + std::to_string(request.rig_id()));
    return;
  }
  const std::string label = "rig " + std::to_string(rig->id()) + " '" + rig->name() + "'";
  const DrawableMesh* mesh = rig->drawable_mesh();
  if (mesh == nullptr) {
    reply.set_status(v1::STATUS_CODE_FAILED_PRECONDITION);
    reply.set_message("get_rig_mesh: " + label +
                      " has no drawable mesh (its rig file predates version 5): rebuild the rig "
                      "with facerelay-rig build and register it again");
    return;
  }
  *reply.mutable_get_rig_mesh() =
      rig_mesh_result(rig->id(), rig->units(), rig->rest_positions(), *mesh);
  reply.set_status(v1::STATUS_CODE_OK);
  reply.set_message("get_rig_mesh: " + label + ", " + std::to_string(mesh->vertex_count) +
                    " vertices, " + std::to_string(mesh->triangle_count()) + " triangles");
}

}  // namespace facerelay::server
