// facerelay-rig layout-check: a marker layout read and checked as build reads it, on the
// mesh it indexes, with every marker's vertex, position and roles (for the viewer's
// marker editor and its test: a saved layout is one build accepts).

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "clients/common/command_line.h"
#include "clients/rig/commands.h"
#include "clients/rig/rig_options.h"
#include "core/marker_layout.h"
#include "core/mesh_io/mesh_import.h"
#include "core/units.h"

namespace facerelay::rig_tool {
namespace {

bool contains(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

/// The roles of marker `name`, space-separated ("rigid upper_lip mouth_corner_right"), or
/// "-".
std::string roles_of(const MarkerLayout& layout, const std::string& name) {
  std::string roles;
  const auto add = [&roles](const char* role) {
    roles += (roles.empty() ? "" : " ") + std::string(role);
  };
  if (contains(layout.rigid, name)) add("rigid");
  if (contains(layout.upper_lip, name)) add("upper_lip");
  if (contains(layout.lower_lip, name)) add("lower_lip");
  if (layout.mouth_corners[0] == name) add("mouth_corner_right");
  if (layout.mouth_corners[1] == name) add("mouth_corner_left");
  return roles.empty() ? "-" : roles;
}

}  // namespace

int run_layout_check(const std::vector<std::string>& args) {
  const Options options =
      cli::parse_options(args, {"--layout", "--mesh", "--mesh-units", "--mesh-weld"}, {}, {});
  const fs::path layout_path = options.required("layout-check", "--layout");
  const fs::path mesh_path = options.required("layout-check", "--mesh");
  const mesh_io::MeshReadOptions read_options = mesh_read_options(options);
  const MarkerLayout layout = read_marker_layout(layout_path);
  mesh_io::MeshRead read = mesh_io::read_mesh(mesh_path, read_options);
  // As build: a file that states its unit is converted to the layout's; a unit only
  // named (--mesh-units, the default) must be the layout's.
  Units units = read.units;
  std::string converted;
  if (read.is_unit_stated && layout.units != units) {
    read.mesh.V *= unit_scale(units, layout.units);
    converted = std::string(", converted from ") + units_name(units);
    units = layout.units;
  }
  check_layout_units("layout-check", layout, layout_path, units, read.units_source);
  layout.check(read.mesh.vertex_count());
  // key_triangle_indices throws for a triangle naming an unknown marker (validated above).
  const std::size_t key_triangles = layout.key_triangle_indices().size();

  std::printf("layout-check %s on %s: accepted\n", layout_path.string().c_str(),
              mesh_path.string().c_str());
  std::printf("  layout       %s: %zu markers, %zu key triangles, units %s\n", layout.name.c_str(),
              layout.markers.size(), key_triangles, units_name(layout.units));
  std::printf("  mesh         %zu vertices (%s), positions in %s (%s%s)\n",
              read.mesh.vertex_count(), read.reader.c_str(), units_name(units),
              read.units_source.c_str(), converted.c_str());
  std::printf("  roles        rigid %zu, upper_lip %zu, lower_lip %zu, mouth_corners %s %s\n",
              layout.rigid.size(), layout.upper_lip.size(), layout.lower_lip.size(),
              layout.mouth_corners[0].c_str(), layout.mouth_corners[1].c_str());
  for (const LayoutMarker& marker : layout.markers) {
    const auto v = static_cast<Eigen::Index>(marker.vertex);
    std::printf("  marker %s %d %.9g %.9g %.9g %s\n", marker.name.c_str(), marker.vertex,
                read.mesh.V(v, 0), read.mesh.V(v, 1), read.mesh.V(v, 2),
                roles_of(layout, marker.name).c_str());
  }
  return 0;
}

}  // namespace facerelay::rig_tool
