#pragma once
// What facerelay-rig's commands share: the build options of a command line (build, and
// inspect, which rebuilds with the same ones), the build summary both print, scale
// factors (build --scale, eval --target-scale) and timing.

#include <chrono>
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "clients/common/command_line.h"
#include "core/marker_layout.h"
#include "core/mesh_io/mesh_import.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "core/units.h"

namespace facerelay::rig_tool {

namespace fs = std::filesystem;
// The commands read their command lines with the tools' parser (clients/common).
using cli::Options;
using cli::parse_count;
using cli::parse_number;
using cli::UsageError;

using Clock = std::chrono::steady_clock;

/// Seconds from `start` to now.
double seconds_since(Clock::time_point start);

/// The build options' names, for cli::parse_options.
inline const std::vector<std::string> kBuildValued = {"--band-width-key-edges", "--smoothing",
                                                      "--scale", "--jaw-markers", "--jaw-hinge"};
inline const std::vector<std::string> kBuildFlags = {"--ict", "--no-lip-masks"};

/// The build options of a command line, checked before any file is read.
struct BuildChoices {
  bool is_ict_forced = false;
  std::optional<double> band_width_key_edges;
  std::optional<int> smoothing;
  bool has_lip_masks = true;
  std::optional<Eigen::Vector3d> scale;  ///< --scale: the mesh scaled by scaled_identity first
  std::optional<std::vector<std::string>> jaw_markers;  ///< --jaw-markers
  std::optional<std::vector<std::string>> jaw_hinge;    ///< --jaw-hinge (empty: none)
};

/// The build options of `options`. \throw cli::UsageError naming the option.
BuildChoices build_choices(const Options& options);

/// The build options for `mesh` and `layout` in `units`: the ICT kit's vertex ranges with
/// --ict, else the head's own analysis (analyse_head, head_rig_build_options); and lines
/// saying which, for the report.
/// \throw InvalidInputError from analyse_head.
RigBuildOptions build_options(const BuildChoices& c, const PolygonMesh& mesh,
                              const MarkerLayout& layout, Units units,
                              std::vector<std::string>& description);

/// Checks that `layout` (read from `path`) was made for a mesh in `units`: a layout holds
/// vertex indices of one mesh and states that mesh's unit, so a mesh in another unit is
/// another mesh, or one of the two files states the wrong unit. Nothing is converted.
/// \throw InvalidInputError naming `command`, the layout, both units and where the mesh's
///        unit came from (`units_source`).
void check_layout_units(const std::string& command, const MarkerLayout& layout,
                        const std::filesystem::path& path, Units units,
                        const std::string& units_source);

/// The mesh's read options of a command line taking `--mesh`: `--mesh-units mm|cm|m`
/// (names the unit, wins over the file's) and `--mesh-weld position|none` (build, export
/// --mesh, layout-check). \throw cli::UsageError naming the option and the bad value.
mesh_io::MeshReadOptions mesh_read_options(const Options& options);

/// Prints fold count, vertex classes, rows and build time per step.
void print_build_summary(const BuildResult& r);

/// Whether the rig can be driven by Live Link Face curves (its example shapes, of which
/// how many ARKit names), as one line for build and inspect.
std::string curve_drive_summary(const Rig& rig);

/// The diagonal of an anisotropic scale written "sx,sy,sz", each factor positive.
/// \throw cli::UsageError naming `option` and `text` otherwise.
Eigen::Vector3d parse_scale(const std::string& option, const std::string& text);

}  // namespace facerelay::rig_tool
