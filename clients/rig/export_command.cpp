// facerelay-rig export: a rig's rest mesh for renderers, as binary glTF (rig_gltf.h).

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "clients/common/command_line.h"
#include "clients/rig/commands.h"
#include "clients/rig/rig_options.h"
#include "core/rig.h"
#include "core/rig_file.h"
#include "core/units.h"
#include "core/mesh_io/glb.h"
#include "core/mesh_io/rig_gltf.h"

namespace facerelay::rig_tool {

int run_export(const std::vector<std::string>& args) {
  const Options options = cli::parse_options(args, {"--rig", "--gltf"}, {}, {});
  const fs::path rig_path = options.required("export", "--rig");
  const fs::path out_path = options.required("export", "--gltf");
  const Clock::time_point start = Clock::now();
  const Rig rig = read_rig(rig_path);
  mesh_io::RigGltfSummary summary;
  const std::vector<std::uint8_t> glb = mesh_io::rig_glb(rig, &summary);
  if (out_path.has_parent_path()) fs::create_directories(out_path.parent_path());
  mesh_io::write_file_bytes(out_path, glb);
  std::printf("export %s -> %s\n", rig_path.string().c_str(), out_path.string().c_str());
  std::printf(
      "  vertices     %zu (the stream's, in its order) + %zu copies at UV seams "
      "(attribute _STREAM_VERTEX: each vertex's stream index)\n",
      summary.stream_vertices, summary.seam_copies);
  std::printf("  triangles    %zu in %zu primitives (one per part)\n", summary.triangles,
              summary.primitives);
  std::printf("  units        %s -> m (x %g)\n", units_name(rig.units), summary.metres_per_unit);
  std::printf("  morph        %zu targets%s\n", summary.morph_targets,
              summary.morph_targets > 0 ? " (names in the mesh's extras.targetNames)"
                                        : " (the rig has no example shapes)");
  std::printf("  file         %zu bytes in %.3f s\n", glb.size(), seconds_since(start));
  return 0;
}

}  // namespace facerelay::rig_tool
