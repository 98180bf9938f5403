#pragma once
// The face kit's data that many tests read, each loaded once per test program on first
// use: the ICT model, the ict39 layout, identities and the alex_rom_3 take.

#include <map>
#include <string>

#include "core/face_model.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/mesh.h"
#include "core/obj.h"
#include "core/take.h"
#include "test_data.h"

namespace facerelay::test {

inline const FaceModel& ict_model() {
  static const FaceModel model(ict_kit());
  return model;
}

inline const MarkerLayout& ict39_layout() {
  static const MarkerLayout layout = read_marker_layout(ict_kit() / "markers" / "ict39.json");
  return layout;
}

/// identities/NAME.obj (actor, target_a, target_b) with its faces.
inline const PolygonMesh& kit_identity(const std::string& name) {
  static std::map<std::string, PolygonMesh> meshes;
  auto it = meshes.find(name);
  if (it == meshes.end())
    it = meshes.emplace(name, read_obj(ict_kit() / "identities" / (name + ".obj"))).first;
  return it->second;
}

inline const Take& alex_rom_3() {
  static const Take take = read_live_link_csv(data_path("takes/arkit/alex_rom_3.csv"));
  return take;
}

}  // namespace facerelay::test
