#include "clients/rig/rig_options.h"

#include <cstdint>
#include <cstdio>

#include "core/curve_drive.h"
#include "core/errors.h"
#include "core/head_analysis.h"
#include "core/head_rig_options.h"

namespace facerelay::rig_tool {
namespace {

/// "A,B,C" as {"A", "B", "C"}; "none" as {}.
std::vector<std::string> parse_names(const std::string& option, const std::string& text) {
  std::vector<std::string> names;
  if (text == "none") return names;
  std::size_t begin = 0;
  while (true) {
    const std::size_t end = text.find(',', begin);
    names.push_back(text.substr(begin, end == std::string::npos ? end : end - begin));
    if (names.back().empty())
      throw UsageError("option " + option + " has an empty marker name in '" + text + "'");
    if (end == std::string::npos) return names;
    begin = end + 1;
  }
}

}  // namespace

void check_layout_units(const std::string& command, const MarkerLayout& layout,
                        const std::filesystem::path& path, Units units,
                        const std::string& units_source) {
  if (layout.units == units) return;
  throw InvalidInputError(command + ": layout '" + layout.name + "' (" + path.string() +
                          ") indexes a mesh in " + units_name(layout.units) + ", the mesh is in " +
                          units_name(units) + " (" + units_source +
                          "): a layout's vertices index one mesh, so one of the two units is "
                          "wrong; correct it or the layout's \"units\"");
}

mesh_io::MeshReadOptions mesh_read_options(const Options& options) {
  mesh_io::MeshReadOptions read_options;
  if (options.has("--mesh-units")) {
    const std::optional<Units> parsed = parse_units(options.value("--mesh-units"));
    if (!parsed) {
      throw UsageError("option --mesh-units takes mm, cm or m, got '" +
                       options.value("--mesh-units") + "'");
    }
    read_options.units = *parsed;
  }
  if (options.has("--mesh-weld")) {
    const std::optional<mesh_io::MeshWeld> weld =
        mesh_io::parse_mesh_weld(options.value("--mesh-weld"));
    if (!weld) {
      throw UsageError("option --mesh-weld takes position or none, got '" +
                       options.value("--mesh-weld") + "'");
    }
    read_options.weld = *weld;
  }
  return read_options;
}

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

BuildChoices build_choices(const Options& options) {
  BuildChoices c;
  c.is_ict_forced = options.has("--ict");
  if (options.has("--band-width-key-edges")) {
    const double x =
        parse_number("--band-width-key-edges", options.value("--band-width-key-edges"));
    if (!(x > 0.0)) throw UsageError("option --band-width-key-edges needs a positive number");
    c.band_width_key_edges = x;
  }
  if (options.has("--smoothing")) {
    const std::uint64_t n = parse_count("--smoothing", options.value("--smoothing"));
    if (n > 1000) throw UsageError("option --smoothing takes at most 1000 sweeps");
    c.smoothing = static_cast<int>(n);
  }
  c.has_lip_masks = !options.has("--no-lip-masks");
  if (options.has("--scale")) c.scale = parse_scale("--scale", options.value("--scale"));
  if (options.has("--jaw-markers")) {
    c.jaw_markers = parse_names("--jaw-markers", options.value("--jaw-markers"));
    if (c.jaw_markers->empty()) throw UsageError("option --jaw-markers needs at least one marker");
  }
  if (options.has("--jaw-hinge")) {
    c.jaw_hinge = parse_names("--jaw-hinge", options.value("--jaw-hinge"));
    if (c.jaw_hinge->size() != 0 && c.jaw_hinge->size() != 2)
      throw UsageError("option --jaw-hinge takes two markers A,B or 'none'");
  }
  return c;
}

/// The build options for `mesh` and `layout`, and lines saying which.
RigBuildOptions build_options(const BuildChoices& c, const PolygonMesh& mesh,
                              const MarkerLayout& layout, Units units,
                              std::vector<std::string>& description) {
  RigBuildOptions o;
  if (c.is_ict_forced) {
    o = ict_rig_build_options("CHIN_C", units);
    description.push_back(std::string("ICT head's vertex ranges (ict_rig_build_options, --ict)") +
                          (units != Units::Centimetres
                               ? std::string(", its lengths in ") + units_name(units)
                               : std::string()));
  } else {
    const Clock::time_point start = Clock::now();
    const HeadAnalysis analysis = analyse_head(mesh, layout);
    o = head_rig_build_options(mesh, layout, analysis);
    char line[96];
    std::snprintf(line, sizeof line,
                  "the head's parts and sockets, found in %.2f s:", seconds_since(start));
    description.emplace_back(line);
    for (const std::string& l : describe(analysis)) description.push_back("  " + l);
  }
  if (c.band_width_key_edges) {
    o.band.width = 0.0;
    o.band.width_in_key_edges = *c.band_width_key_edges;
  }
  if (c.smoothing) o.smoothing_iterations = *c.smoothing;
  o.apply_lip_masks = c.has_lip_masks;
  if (c.jaw_markers) o.jaw.markers = *c.jaw_markers;
  if (c.jaw_hinge) o.jaw.hinge_markers = *c.jaw_hinge;
  char line[160];
  std::snprintf(line, sizeof line, "band %g key edges, smoothing %d, lip masks %s",
                o.band.width_in_key_edges, o.smoothing_iterations,
                o.apply_lip_masks ? "on" : "off");
  description.emplace_back(line);
  return o;
}

void print_build_summary(const BuildResult& r) {
  std::size_t inside = 0, band_edge = 0, band_corner = 0, unmoved = 0, off_skin = 0;
  std::size_t markers = 0, nearest = 0, part_marker = 0, still = 0, jaw = 0, upper = 0, lower = 0;
  for (std::size_t v = 0; v < r.vertex_class.size(); ++v) {
    const RowSource source = r.row_source[v];
    const bool on_skin = source == RowSource::skin || source == RowSource::marker;
    if (!on_skin) {
      ++off_skin;
    } else {
      switch (r.vertex_class[v]) {
        case VertexClass::inside:
          ++inside;
          break;
        case VertexClass::band_edge:
          ++band_edge;
          break;
        case VertexClass::band_corner:
          ++band_corner;
          break;
        case VertexClass::unmoved:
          ++unmoved;
          break;
      }
    }
    markers += source == RowSource::marker;
    nearest += source == RowSource::nearest_skin;
    part_marker += source == RowSource::part_marker;
    still += source == RowSource::still;
    jaw += source == RowSource::jaw;
    if (r.lip_reached[v]) (r.lip_side[v] == LipSide::Lower ? lower : upper) += 1;
  }
  const RigBuildTimings& t = r.timings;
  std::printf("  sphere       %d iterations, %d folded triangles\n", r.sphere_iterations, r.folded);
  std::printf(
      "  classes      skin: inside %zu, band edge %zu, band corner %zu, unmoved %zu; off the "
      "skin %zu\n",
      inside, band_edge, band_corner, unmoved, off_skin);
  std::printf(
      "  rows         %zu markers one-hot; off the skin: %zu nearest skin, %zu a part's "
      "marker, %zu the jaw, %zu still\n",
      markers, nearest, part_marker, jaw, still);
  std::printf("  lips         %zu upper, %zu lower; %d mask fallbacks\n", upper, lower,
              r.mask_fallbacks);
  std::printf(
      "  weights      %ld non-zeros (%.2f per vertex)\n", static_cast<long>(r.W.nonZeros()),
      r.W.rows() ? static_cast<double>(r.W.nonZeros()) / static_cast<double>(r.W.rows()) : 0.0);
  std::printf(
      "  build time   %.3f s = prepare %.3f + sphere %.3f + locate %.3f + lips %.3f + smooth "
      "%.3f + parts %.3f\n",
      t.total, t.prepare, t.parameterize, t.locate, t.lips, t.smooth, t.parts);
}

Eigen::Vector3d parse_scale(const std::string& option, const std::string& text) {
  Eigen::Vector3d scale;
  std::size_t begin = 0;
  for (int c = 0; c < 3; ++c) {
    const std::size_t comma = text.find(',', begin);
    if ((c < 2) != (comma != std::string::npos)) {
      throw UsageError("option " + option + " needs three factors sx,sy,sz, got '" + text + "'");
    }
    scale[c] = parse_number(option, text.substr(begin, c < 2 ? comma - begin : std::string::npos));
    if (!(scale[c] > 0.0)) {
      throw UsageError("option " + option + " needs positive factors, got '" + text + "'");
    }
    begin = comma + 1;
  }
  return scale;
}

std::string curve_drive_summary(const Rig& rig) {
  if (!rig.shapes) {
    return "no (no example shapes: built without --examples or with --no-curve-drive, or a rig "
           "file of version 5 or older)";
  }
  const std::size_t named = arkit_example_count(*rig.shapes);
  const std::size_t count = rig.shapes->example_count();
  return std::string(named > 0 ? "yes" : "no") + ": " + std::to_string(count) +
         " example shapes, " + std::to_string(named) + " of them named like ARKit's blendshapes" +
         (named == 0 ? "" : " (driven by the Live Link Face curves of the same names)");
}

}  // namespace facerelay::rig_tool
