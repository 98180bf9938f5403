#include "core/mesh_io/rig_gltf.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "core/errors.h"
#include "core/units.h"
#include "core/mesh_io/glb.h"

namespace facerelay::mesh_io {
namespace {

using nlohmann::json;

// glTF enums (specification 5.1.1, 5.11.5, 5.24.5).
constexpr int kFloat = 5126;
constexpr int kUnsignedInt = 5125;
constexpr int kArrayBuffer = 34962;
constexpr int kElementArrayBuffer = 34963;
constexpr int kTriangles = 4;

/// The BIN chunk and the JSON arrays that describe it.
class BufferBuilder {
 public:
  /// Appends `values` as one buffer view and one accessor; returns the accessor's index.
  /// `type` is "SCALAR", "VEC2" or "VEC3"; min and max are written when `with_bounds`.
  template <typename T>
  int accessor(const std::vector<T>& values, int component_type, const char* type, int components,
               int target, bool with_bounds) {
    const std::size_t offset = bin_.size();
    bin_.resize(offset + values.size() * sizeof(T));
    if (!values.empty())
      std::memcpy(bin_.data() + offset, values.data(), values.size() * sizeof(T));
    bin_.resize((bin_.size() + 3) / 4 * 4, 0);
    views_.push_back({{"buffer", 0},
                      {"byteOffset", offset},
                      {"byteLength", values.size() * sizeof(T)},
                      {"target", target}});
    json a = {{"bufferView", views_.size() - 1},
              {"componentType", component_type},
              {"count", values.size() / static_cast<std::size_t>(components)},
              {"type", type}};
    if (with_bounds) {
      std::vector<double> lo(static_cast<std::size_t>(components),
                             std::numeric_limits<double>::infinity());
      std::vector<double> hi(static_cast<std::size_t>(components),
                             -std::numeric_limits<double>::infinity());
      for (std::size_t i = 0; i < values.size(); ++i) {
        const std::size_t k = i % static_cast<std::size_t>(components);
        lo[k] = std::min(lo[k], static_cast<double>(values[i]));
        hi[k] = std::max(hi[k], static_cast<double>(values[i]));
      }
      a["min"] = lo;
      a["max"] = hi;
    }
    accessors_.push_back(std::move(a));
    return static_cast<int>(accessors_.size() - 1);
  }

  std::vector<std::uint8_t>& bin() { return bin_; }
  json& views() { return views_; }
  json& accessors() { return accessors_; }

 private:
  std::vector<std::uint8_t> bin_;
  json views_ = json::array();
  json accessors_ = json::array();
};

/// The glTF vertices: the #V stream vertices, then one copy per further UV of a vertex.
struct SplitVertices {
  std::vector<std::uint32_t> source;   ///< stream vertex of each glTF vertex
  std::vector<float> uvs;              ///< 2 per glTF vertex (glTF's v), or empty
  std::vector<std::uint32_t> corners;  ///< 3 per triangle, glTF vertex indices
};

SplitVertices split_at_uv_seams(const DrawableMesh& mesh) {
  SplitVertices s;
  const std::uint32_t V = mesh.vertex_count;
  s.source.resize(V);
  for (std::uint32_t v = 0; v < V; ++v) s.source[v] = v;
  s.corners = mesh.triangles;
  if (mesh.corner_uvs.empty()) return s;
  s.uvs.assign(2 * static_cast<std::size_t>(V), 0.0f);
  std::vector<bool> has_uv(V, false);
  std::map<std::pair<std::uint32_t, std::array<float, 2>>, std::uint32_t> copies;
  for (std::size_t c = 0; c < mesh.triangles.size(); ++c) {
    const std::uint32_t v = mesh.triangles[c];
    const std::array<float, 2> uv = {mesh.corner_uvs[2 * c], 1.0f - mesh.corner_uvs[2 * c + 1]};
    if (!has_uv[v]) {
      has_uv[v] = true;
      s.uvs[2 * v] = uv[0];
      s.uvs[2 * v + 1] = uv[1];
      continue;
    }
    if (s.uvs[2 * v] == uv[0] && s.uvs[2 * v + 1] == uv[1]) continue;
    const auto [it, is_new] =
        copies.emplace(std::make_pair(v, uv), static_cast<std::uint32_t>(s.source.size()));
    if (is_new) {
      s.source.push_back(v);
      s.uvs.push_back(uv[0]);
      s.uvs.push_back(uv[1]);
    }
    s.corners[c] = it->second;
  }
  return s;
}

/// 3 floats per glTF vertex from 3 per stream vertex, times `scale`.
std::vector<float> per_gltf_vertex(const SplitVertices& s, const float* xyz, double scale) {
  std::vector<float> out(3 * s.source.size());
  for (std::size_t g = 0; g < s.source.size(); ++g) {
    for (std::size_t k = 0; k < 3; ++k) {
      out[3 * g + k] = static_cast<float>(scale * static_cast<double>(xyz[3 * s.source[g] + k]));
    }
  }
  return out;
}

/// Unit normals per glTF vertex, or empty when the mesh has none or a zero normal (a
/// vertex no face uses), which glTF does not allow.
std::vector<float> unit_normals(const SplitVertices& s, const DrawableMesh& mesh) {
  if (mesh.normals.empty()) return {};
  std::vector<float> out = per_gltf_vertex(s, mesh.normals.data(), 1.0);
  for (std::size_t g = 0; g < s.source.size(); ++g) {
    const double length =
        std::sqrt(double(out[3 * g]) * out[3 * g] + double(out[3 * g + 1]) * out[3 * g + 1] +
                  double(out[3 * g + 2]) * out[3 * g + 2]);
    if (!(length > 0.5)) return {};
    for (std::size_t k = 0; k < 3; ++k)
      out[3 * g + k] = static_cast<float>(out[3 * g + k] / length);
  }
  return out;
}

}  // namespace

std::vector<std::uint8_t> rig_glb(const Rig& rig, RigGltfSummary* summary) {
  rig.check("rig_glb");
  if (!rig.mesh) {
    throw InvalidInputError("rig_glb: rig '" + rig.name +
                            "' has no drawable mesh (a rig file of version 4 or older, or a "
                            "target without faces): nothing to export");
  }
  return mesh_glb(rig.name, rig.rest, rig.units, *rig.mesh, rig.shapes ? &*rig.shapes : nullptr,
                  summary);
}

std::vector<std::uint8_t> mesh_glb(const std::string& name, const std::vector<float>& rest,
                                   Units units, const DrawableMesh& mesh,
                                   const ExampleShapes* shapes, RigGltfSummary* summary) {
  mesh.check("mesh_glb");
  if (rest.size() != 3 * static_cast<std::size_t>(mesh.vertex_count)) {
    throw InvalidInputError("mesh_glb: " + std::to_string(rest.size()) +
                            " rest coordinates for a drawable mesh of " +
                            std::to_string(mesh.vertex_count) + " vertices");
  }
  if (shapes != nullptr) shapes->check("mesh_glb", mesh.vertex_count);
  const double metres = unit_scale(units, Units::Metres);
  const SplitVertices split = split_at_uv_seams(mesh);

  BufferBuilder buffer;
  json attributes;
  attributes["POSITION"] = buffer.accessor(per_gltf_vertex(split, rest.data(), metres), kFloat,
                                           "VEC3", 3, kArrayBuffer, true);
  const std::vector<float> normals = unit_normals(split, mesh);
  if (!normals.empty()) {
    attributes["NORMAL"] = buffer.accessor(normals, kFloat, "VEC3", 3, kArrayBuffer, false);
  }
  if (!split.uvs.empty()) {
    attributes["TEXCOORD_0"] = buffer.accessor(split.uvs, kFloat, "VEC2", 2, kArrayBuffer, false);
  }
  const std::size_t copies = split.source.size() - mesh.vertex_count;
  {
    const std::vector<float> stream(split.source.begin(), split.source.end());
    attributes["_STREAM_VERTEX"] =
        buffer.accessor(stream, kFloat, "SCALAR", 1, kArrayBuffer, false);
  }

  json targets = json::array();
  json target_names = json::array();
  if (shapes != nullptr) {
    for (std::size_t e = 0; e < shapes->example_count(); ++e) {
      const float* column =
          shapes->deltas.data() + static_cast<Eigen::Index>(e) * shapes->deltas.rows();
      targets.push_back({{"POSITION", buffer.accessor(per_gltf_vertex(split, column, metres),
                                                      kFloat, "VEC3", 3, kArrayBuffer, true)}});
      target_names.push_back(shapes->names[e]);
    }
  }

  std::map<std::string, int> material_of;
  json materials = json::array();
  json primitives = json::array();
  for (const DrawablePart& part : mesh.parts) {
    if (part.triangle_count == 0) continue;
    const auto [it, is_new] = material_of.emplace(part.name, static_cast<int>(materials.size()));
    if (is_new) {
      json material = {{"pbrMetallicRoughness", {{"metallicFactor", 0.0}}}};
      if (!part.name.empty()) material["name"] = part.name;
      materials.push_back(std::move(material));
    }
    const auto first = split.corners.begin() + 3 * static_cast<std::ptrdiff_t>(part.first_triangle);
    const std::vector<std::uint32_t> indices(
        first, first + 3 * static_cast<std::ptrdiff_t>(part.triangle_count));
    json primitive = {{"attributes", attributes},
                      {"indices", buffer.accessor(indices, kUnsignedInt, "SCALAR", 1,
                                                  kElementArrayBuffer, false)},
                      {"material", it->second},
                      {"mode", kTriangles}};
    if (!targets.empty()) primitive["targets"] = targets;
    primitives.push_back(std::move(primitive));
  }
  if (primitives.empty()) {
    throw InvalidInputError("mesh_glb: '" + name + "' has a drawable mesh without triangles");
  }

  json gltf_mesh = {{"name", name}, {"primitives", primitives}};
  if (!targets.empty()) {
    gltf_mesh["weights"] = std::vector<double>(targets.size(), 0.0);
    gltf_mesh["extras"] = {{"targetNames", target_names}};
  }
  json node = {{"mesh", 0}};
  if (!name.empty()) node["name"] = name;
  const std::size_t bin_length = buffer.bin().size();
  const json document = {
      {"asset", {{"version", "2.0"}, {"generator", "facerelay-rig export"}}},
      {"scene", 0},
      {"scenes", json::array({{{"nodes", {0}}}})},
      {"nodes", json::array({node})},
      {"meshes", json::array({gltf_mesh})},
      {"materials", materials},
      {"accessors", buffer.accessors()},
      {"bufferViews", buffer.views()},
      {"buffers", json::array({{{"byteLength", bin_length}}})},
  };
  if (summary != nullptr) {
    summary->stream_vertices = mesh.vertex_count;
    summary->seam_copies = copies;
    summary->triangles = mesh.triangle_count();
    summary->primitives = primitives.size();
    summary->morph_targets = targets.size();
    summary->metres_per_unit = metres;
  }
  return glb_bytes({document.dump(), std::move(buffer.bin())});
}

}  // namespace facerelay::mesh_io
