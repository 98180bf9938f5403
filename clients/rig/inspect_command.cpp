// facerelay-rig inspect: coloured PLY files of how a rig was built (the sphere, vertex
// classes, key-point weights, lips, lip line), rebuilt from its mesh and layout.

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/SparseCore>

#include "clients/common/command_line.h"
#include "clients/rig/commands.h"
#include "clients/rig/rig_options.h"
#include "core/errors.h"
#include "core/face_kit.h"
#include "core/lip_line.h"
#include "core/marker_layout.h"
#include "core/mesh_topology.h"
#include "core/obj.h"
#include "core/ply.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "core/rig_file.h"
#include "core/units.h"
#include "core/weight_matrix.h"

namespace facerelay::rig_tool {
namespace {

using Colour = Eigen::Matrix<std::uint8_t, 1, 3>;

Colour rgb(int r, int g, int b) {
  return Colour(static_cast<std::uint8_t>(r), static_cast<std::uint8_t>(g),
                static_cast<std::uint8_t>(b));
}

/// A file name part from a marker name: letters, digits, '-' and '_' kept, others '_'.
std::string file_safe(const std::string& name) {
  std::string out = name;
  for (char& c : out) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') c = '_';
  }
  return out;
}

}  // namespace

int run_inspect(const std::vector<std::string>& args) {
  std::vector<std::string> valued = {"--rig", "--mesh", "--layout", "--out", "--key"};
  valued.insert(valued.end(), kBuildValued.begin(), kBuildValued.end());
  const Options options = cli::parse_options(args, valued, {}, kBuildFlags);
  const fs::path rig_path = options.required("inspect", "--rig");
  const fs::path mesh_path = options.required("inspect", "--mesh");
  const fs::path layout_path = options.required("inspect", "--layout");
  const fs::path out_dir = options.required("inspect", "--out");
  const BuildChoices choices = build_choices(options);

  const Rig rig = read_rig(rig_path);
  PolygonMesh mesh = read_obj(mesh_path);
  if (choices.scale) mesh.V = scaled_identity(mesh.V, *choices.scale);
  const MarkerLayout layout = read_marker_layout(layout_path);
  check_layout_units("inspect", layout, layout_path, rig.units, "the rig's unit");
  if (rig.vertex_count != mesh.vertex_count() || rig.marker_names.size() != layout.markers.size()) {
    throw InvalidInputError(
        "inspect: rig '" + rig_path.string() + "' has " + std::to_string(rig.vertex_count) +
        " vertices and " + std::to_string(rig.marker_names.size()) + " markers; mesh '" +
        mesh_path.string() + "' has " + std::to_string(mesh.vertex_count()) + " and layout '" +
        layout_path.string() + "' " + std::to_string(layout.markers.size()));
  }
  int key = -1;
  if (options.has("--key")) {
    key = layout.marker_index(options.value("--key"));
    if (key < 0) {
      throw InvalidInputError("inspect: layout '" + layout.name + "' has no marker '" +
                              options.value("--key") + "'");
    }
  }
  std::vector<std::string> description;
  const RigBuildOptions build = build_options(choices, mesh, layout, rig.units, description);
  const BuildResult result = build_weights(mesh, layout, build);

  // The rebuilt weights against the rig file's (float, entries under 1e-7 dropped).
  const Eigen::SparseMatrix<double, Eigen::RowMajor> file_W = to_sparse(rig.W);
  const double max_difference = file_W.rows() == result.W.rows() && file_W.cols() == result.W.cols()
                                    ? Eigen::MatrixXd(file_W - result.W).cwiseAbs().maxCoeff()
                                    : std::numeric_limits<double>::infinity();

  fs::create_directories(out_dir);
  const auto V = static_cast<Eigen::Index>(mesh.vertex_count());
  std::vector<fs::path> written;
  const auto write = [&](const std::string& name, const PolygonMesh& m, const VertexColours& c) {
    const fs::path path = out_dir / name;
    write_ply(path, m, c);
    written.push_back(path);
  };

  // The sphere: off-skin vertices at the centre, faces that use them left out.
  PolygonMesh sphere;
  sphere.V = result.sphere;
  std::vector<std::uint8_t> is_off_skin(static_cast<std::size_t>(V), 0);
  for (Eigen::Index v = 0; v < V; ++v) {
    if (!sphere.V.row(v).allFinite()) {
      is_off_skin[static_cast<std::size_t>(v)] = 1;
      sphere.V.row(v).setZero();
    }
  }
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    const auto corners = mesh.face(f);
    if (std::none_of(corners.begin(), corners.end(),
                     [&](int v) { return is_off_skin[static_cast<std::size_t>(v)] != 0; }))
      sphere.add_face(corners);
  }
  const Colour inside = rgb(40, 170, 60), band_edge = rgb(245, 150, 30),
               band_corner = rgb(200, 40, 200), unmoved = rgb(150, 150, 150);
  VertexColours classes(V, 3);
  for (Eigen::Index v = 0; v < V; ++v) {
    switch (result.vertex_class[static_cast<std::size_t>(v)]) {
      case VertexClass::inside:
        classes.row(v) = inside;
        break;
      case VertexClass::band_edge:
        classes.row(v) = band_edge;
        break;
      case VertexClass::band_corner:
        classes.row(v) = band_corner;
        break;
      case VertexClass::unmoved:
        classes.row(v) = unmoved;
        break;
    }
  }
  write("sphere.ply", sphere, classes);
  write("classes.ply", mesh, classes);

  // Each key point's weight, 0 to 1 on the colour ramp.
  for (Eigen::Index k = 0; k < static_cast<Eigen::Index>(layout.markers.size()); ++k) {
    if (key >= 0 && k != key) continue;
    Eigen::VectorXd w = Eigen::VectorXd::Zero(V);
    for (Eigen::Index v = 0; v < V; ++v) w(v) = result.W.coeff(v, k);
    VertexColours c(V, 3);
    for (Eigen::Index v = 0; v < V; ++v) c.row(v) = colour_ramp(w(v), 0.0, 1.0);
    write("weight_" + file_safe(layout.markers[static_cast<std::size_t>(k)].name) + ".ply", mesh,
          c);
  }

  const Colour upper = rgb(40, 90, 230), lower = rgb(220, 40, 40), grey = rgb(150, 150, 150),
               yellow = rgb(240, 220, 40);
  VertexColours lips(V, 3);
  for (Eigen::Index v = 0; v < V; ++v) {
    const auto u = static_cast<std::size_t>(v);
    lips.row(v) = !result.lip_reached[u]                 ? grey
                  : result.lip_side[u] == LipSide::Lower ? lower
                                                         : upper;
  }
  write("lips.ply", mesh, lips);

  // The lip line as build_weights finds it: the open mouth's boundary on the skin.
  std::string lip_line_note;
  try {
    const int right = layout.marker_index(layout.mouth_corners[0]);
    const int left = layout.marker_index(layout.mouth_corners[1]);
    const std::vector<int> upper_keys = layout.indices(layout.upper_lip);
    if (right < 0 || left < 0 || upper_keys.empty())
      throw InvalidInputError("the layout names no mouth corners or upper lip");
    const Triangulation triangles = triangulate(mesh);
    const LipLine line = open_mouth_lip_line(
        mesh.V, triangles.F,
        {layout.markers[static_cast<std::size_t>(right)].vertex,
         layout.markers[static_cast<std::size_t>(left)].vertex},
        layout.markers[static_cast<std::size_t>(upper_keys.front())].vertex, is_off_skin);
    VertexColours c = VertexColours::Constant(V, 3, 150);
    for (const int v : line.extension) c.row(v) = yellow;
    for (const int v : line.upper) c.row(v) = upper;
    for (const int v : line.lower) c.row(v) = lower;
    write("lip_line.ply", mesh, c);
    lip_line_note = std::to_string(line.upper.size()) + " upper and " +
                    std::to_string(line.lower.size()) + " lower arc vertices, " +
                    std::to_string(line.extension.size()) + " extension vertices";
  } catch (const InvalidInputError& e) {
    lip_line_note = std::string("not found, lip_line.ply not written: ") + e.what();
  }

  std::printf("inspect %s (mesh %s, layout %s) -> %s\n", rig_path.string().c_str(),
              mesh_path.string().c_str(), layout.name.c_str(), out_dir.string().c_str());
  if (rig.metadata) {
    const RigMetadata& m = *rig.metadata;
    std::printf("  rig file     built with: %s; %d folded, %d sphere iterations, total %.3f s\n",
                m.options.c_str(), m.folded, m.sphere_iterations, m.timings.total);
  }
  std::printf("  unit         %s (the rig's; the mesh is read in it)\n", units_name(rig.units));
  std::printf("  correction   %s\n", example_correction_summary(rig.correction).c_str());
  std::printf("  curve drive  %s\n", curve_drive_summary(rig).c_str());
  std::printf("  drawable     %s\n", rig.mesh ? drawable_mesh_summary(*rig.mesh).c_str()
                                              : "none (a rig file before version 5: rebuild the "
                                                "rig for GetRigMesh)");
  for (std::size_t i = 0; i < description.size(); ++i)
    std::printf("  %s %s\n", i == 0 ? "rebuilt     " : "            ", description[i].c_str());
  print_build_summary(result);
  std::printf("  vs rig file  max |W_rebuilt - W_file| = %.3g%s\n", max_difference,
              max_difference < 1e-6 ? " (the same weights)" : " (built with other options?)");
  std::printf("  lip line     %s\n", lip_line_note.c_str());
  std::printf("  wrote        %zu PLY files of %ld vertices:", written.size(),
              static_cast<long>(V));
  for (std::size_t i = 0; i < written.size() && i < 6; ++i)
    std::printf(" %s", written[i].filename().string().c_str());
  if (written.size() > 6) std::printf(" … (%zu more)", written.size() - 6);
  std::printf("\n");
  return 0;
}

}  // namespace facerelay::rig_tool
