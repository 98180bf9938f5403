#include "clients/lib/rig_mesh.h"

#include <optional>
#include <stdexcept>
#include <string>

#include "clients/lib/errors.h"
#include "core/errors.h"
#include "proto/wire/length_unit.h"
#include "proto/wire/rig_mesh_encoding.h"

namespace facerelay::client {

RigMesh decode_rig_mesh(const v1::GetRigMeshResult& result) {
  const std::string what = "decode_rig_mesh: rig " + std::to_string(result.rig_id());
  RigMesh out;
  out.rig_id = result.rig_id();
  const std::optional<Units> units = wire::units_of(result.unit());
  if (!units) throw ProtocolError(what + ": unknown unit " + std::to_string(result.unit()));
  out.units = *units;
  try {
    out.rest_positions = wire::float32_values(result.rest_positions(), "rest_positions");
    out.mesh.vertex_count = result.vertex_count();
    out.mesh.triangles = wire::uint32_values(result.triangles(), "triangles");
    out.mesh.normals = wire::float32_values(result.normals(), "normals");
    out.mesh.corner_uvs = wire::float32_values(result.corner_uvs(), "corner_uvs");
  } catch (const std::invalid_argument& e) {
    throw ProtocolError(what + ": " + e.what());
  }
  if (out.rest_positions.size() != 3 * static_cast<std::size_t>(result.vertex_count())) {
    throw ProtocolError(what + ": " + std::to_string(out.rest_positions.size()) +
                        " rest coordinates for vertex_count " +
                        std::to_string(result.vertex_count()));
  }
  if (out.mesh.triangles.size() != 3 * static_cast<std::size_t>(result.triangle_count())) {
    throw ProtocolError(what + ": " + std::to_string(out.mesh.triangles.size()) +
                        " triangle indices for triangle_count " +
                        std::to_string(result.triangle_count()));
  }
  for (const v1::MeshPart& part : result.parts()) {
    out.mesh.parts.push_back({part.name(), part.first_triangle(), part.triangle_count()});
  }
  try {
    out.mesh.check(what);
  } catch (const InvalidInputError& e) {
    throw ProtocolError(e.what());
  }
  return out;
}

RigMesh get_rig_mesh(Client& client, std::uint32_t rig_id) {
  v1::Request r;
  r.mutable_get_rig_mesh()->set_rig_id(rig_id);
  const v1::Reply reply = client.request(std::move(r));
  if (!reply.has_get_rig_mesh()) {
    throw ProtocolError("get_rig_mesh: the reply for rig " + std::to_string(rig_id) +
                        " carries no GetRigMeshResult");
  }
  return decode_rig_mesh(reply.get_rig_mesh());
}

}  // namespace facerelay::client
