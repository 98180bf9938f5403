#pragma once
// What the mesh_io tests share: the ICT rig (target_a, ict39) with the kit's UVs, normals
// and parts and a few of its expression shapes, and a GLB's JSON and BIN read back.

#include <cstdint>
#include <cstring>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/drawable_mesh.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "core/mesh_io/glb.h"
#include "test_data.h"

namespace facerelay::test {

/// The rig of `mesh` (PolygonMesh in the kit's cm) with ict39 and the ICT options.
inline Rig ict_rig_of(const PolygonMesh& target) {
  const MarkerLayout layout = read_marker_layout(ict_kit() / "markers/ict39.json");
  const RigBuildOptions options = ict_rig_build_options();
  const BuildResult build = build_weights(target, layout, options);
  return make_rig(target, layout, build, "target_a", rig_build_options_summary(options));
}

/// The rig of the OBJ at `path` (ict_rig_of).
inline Rig ict_rig_from(const std::filesystem::path& path) { return ict_rig_of(read_obj(path)); }

/// The ICT rig of target_a: built from its OBJ with ict39 and the ICT options; with
/// `is_drawn`, the generic neutral's UVs, normals and 12 parts (build --drawable-from) and
/// the shapes jawOpen, eyeBlink_L and mouthSmile_L (example minus generic neutral).
inline Rig ict_rig(bool is_drawn) {
  const PolygonMesh target = read_obj(ict_kit() / "identities/target_a.obj");
  const MarkerLayout layout = read_marker_layout(ict_kit() / "markers/ict39.json");
  const RigBuildOptions options = ict_rig_build_options();
  const BuildResult build = build_weights(target, layout, options);
  MeshAttributes attributes;
  if (is_drawn) read_obj(ict_kit() / "generic_neutral_mesh.obj", &attributes);
  Rig rig =
      make_rig(target, layout, build, "target_a", rig_build_options_summary(options), attributes);
  if (is_drawn) {
    const Vertices neutral = read_obj_vertices(ict_kit() / "generic_neutral_mesh.obj");
    ExampleShapes shapes;
    shapes.names = {"jawOpen", "eyeBlink_L", "mouthSmile_L"};
    shapes.deltas.resize(3 * neutral.rows(), 3);
    for (Eigen::Index e = 0; e < 3; ++e) {
      const Vertices d = read_obj_vertices(ict_kit() / "expressions" /
                                           (shapes.names[static_cast<std::size_t>(e)] + ".obj")) -
                         neutral;
      for (Eigen::Index v = 0; v < d.rows(); ++v)
        for (int a = 0; a < 3; ++a) shapes.deltas(3 * v + a, e) = static_cast<float>(d(v, a));
    }
    rig.shapes = std::move(shapes);
  }
  return rig;
}

/// A GLB's JSON and the data of its accessors.
class GlbReader {
 public:
  explicit GlbReader(const std::vector<std::uint8_t>& glb) : chunks_(mesh_io::parse_glb(glb)) {
    json_ = nlohmann::json::parse(chunks_.json);
  }
  const nlohmann::json& json() const { return json_; }
  const nlohmann::json& primitive(std::size_t p) const {
    return json_["meshes"][0]["primitives"][p];
  }
  /// The values of accessor `a` (float or uint32 components, tightly packed).
  template <typename T>
  std::vector<T> values(int a) const {
    const nlohmann::json& accessor = json_["accessors"][a];
    const nlohmann::json& view = json_["bufferViews"][accessor["bufferView"].get<int>()];
    std::vector<T> out(view["byteLength"].get<std::size_t>() / sizeof(T));
    std::memcpy(out.data(), chunks_.bin.data() + view["byteOffset"].get<std::size_t>(),
                out.size() * sizeof(T));
    return out;
  }

 private:
  mesh_io::GlbChunks chunks_;
  nlohmann::json json_;
};

}  // namespace facerelay::test
