// facerelay-rig export: a rig's rest mesh for renderers, or a mesh file in the numbering a
// rig built on it has (for the viewer's marker editor), as binary glTF (rig_gltf.h).

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "clients/common/command_line.h"
#include "clients/rig/commands.h"
#include "clients/rig/rig_options.h"
#include "core/drawable_mesh.h"
#include "core/mesh_io/glb.h"
#include "core/mesh_io/mesh_import.h"
#include "core/mesh_io/rig_gltf.h"
#include "core/rig.h"
#include "core/rig_file.h"
#include "core/units.h"

namespace facerelay::rig_tool {
namespace {

/// `units_source`: where the unit came from, or "" (a rig's own).
void print_summary(const mesh_io::RigGltfSummary& summary, Units units,
                   const std::string& units_source = "") {
  std::printf(
      "  vertices     %zu (the stream's, in its order) + %zu copies at UV seams "
      "(attribute _STREAM_VERTEX: each vertex's stream index)\n",
      summary.stream_vertices, summary.seam_copies);
  std::printf("  triangles    %zu in %zu primitives (one per part)\n", summary.triangles,
              summary.primitives);
  const std::string source = units_source.empty() ? "" : " (" + units_source + ")";
  std::printf("  units        %s%s -> m (x %g)\n", units_name(units), source.c_str(),
              summary.metres_per_unit);
}

/// export --mesh: the mesh as `build --mesh` reads it (read_mesh: the same vertices in the
/// same order, welded the same way), so that vertex i of the GLB's stream numbering is
/// the vertex a layout's "vertex": i names on a rig built from that file.
int export_mesh(const Options& options, const fs::path& mesh_path, const fs::path& out_path) {
  const Clock::time_point start = Clock::now();
  const mesh_io::MeshRead read = mesh_io::read_mesh(mesh_path, mesh_read_options(options));
  const DrawableMesh drawable = drawable_mesh(read.mesh, read.attributes);
  std::vector<float> rest;
  rest.reserve(3 * read.mesh.vertex_count());
  for (Eigen::Index v = 0; v < read.mesh.V.rows(); ++v) {
    for (Eigen::Index k = 0; k < 3; ++k) rest.push_back(static_cast<float>(read.mesh.V(v, k)));
  }
  mesh_io::RigGltfSummary summary;
  const std::vector<std::uint8_t> glb =
      mesh_io::mesh_glb(mesh_path.stem().string(), rest, read.units, drawable, nullptr, &summary);
  if (out_path.has_parent_path()) fs::create_directories(out_path.parent_path());
  mesh_io::write_file_bytes(out_path, glb);
  std::printf("export %s -> %s\n", mesh_path.string().c_str(), out_path.string().c_str());
  std::printf(
      "  read by      %s: %zu meshes, %zu vertices in the file, %zu joined onto an earlier "
      "vertex; the numbering of a rig built from it\n",
      read.reader.c_str(), read.file_meshes, read.file_vertices, read.welded);
  print_summary(summary, read.units, read.units_source);
  std::printf("  file         %zu bytes in %.3f s\n", glb.size(), seconds_since(start));
  return 0;
}

}  // namespace

int run_export(const std::vector<std::string>& args) {
  const Options options = cli::parse_options(
      args, {"--rig", "--mesh", "--mesh-units", "--mesh-weld", "--gltf"}, {}, {});
  const fs::path out_path = options.required("export", "--gltf");
  if (options.has("--rig") == options.has("--mesh"))
    throw UsageError("export takes one of --rig or --mesh");
  if (options.has("--mesh")) return export_mesh(options, options.value("--mesh"), out_path);
  if (options.has("--mesh-units") || options.has("--mesh-weld"))
    throw UsageError("--mesh-units and --mesh-weld go with export --mesh");
  const fs::path rig_path = options.value("--rig");
  const Clock::time_point start = Clock::now();
  const Rig rig = read_rig(rig_path);
  mesh_io::RigGltfSummary summary;
  const std::vector<std::uint8_t> glb = mesh_io::rig_glb(rig, &summary);
  if (out_path.has_parent_path()) fs::create_directories(out_path.parent_path());
  mesh_io::write_file_bytes(out_path, glb);
  std::printf("export %s -> %s\n", rig_path.string().c_str(), out_path.string().c_str());
  print_summary(summary, rig.units);
  std::printf("  morph        %zu targets%s\n", summary.morph_targets,
              summary.morph_targets > 0 ? " (names in the mesh's extras.targetNames)"
                                        : " (the rig has no example shapes)");
  std::printf("  file         %zu bytes in %.3f s\n", glb.size(), seconds_since(start));
  return 0;
}

}  // namespace facerelay::rig_tool
