// facerelay-rig: builds a rig file from a target mesh and a marker layout, writes PLY
// pictures of how it was built, scores it against the baselines on a face-kit take with
// exact ground truth, and applies it to a recorded marker take.
//
// Exit status: 0 on success, 1 when a file or the core fails, 2 on a usage error.

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <memory>
#include <numbers>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "clients/common/command_line.h"
#include "core/accuracy.h"
#include "core/c3d.h"
#include "core/errors.h"
#include "core/evaluation.h"
#include "core/face_kit.h"
#include "core/face_model.h"
#include "core/lip_line.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/mesh_topology.h"
#include "core/obj.h"
#include "core/ply.h"
#include "core/remapper.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "core/rig_file.h"
#include "core/take.h"
#include "core/trc.h"
#include "core/weight_matrix.h"

namespace {

namespace fs = std::filesystem;
using namespace facerelay;
using Clock = std::chrono::steady_clock;

constexpr const char* kUsage = R"(usage:
  facerelay-rig build   --mesh M.obj --layout L.json --out R.rig [build options]
  facerelay-rig inspect --rig R.rig --mesh M.obj --layout L.json --out DIR [--key NAME]
                        [build options]
  facerelay-rig eval    --rig R.rig --kit DIR --layout L.json --actor A.obj --target T.obj
                        --take TAKE.csv --json OUT.json [--frames N] [--noise-mm S]
                        [--head-motion] [--head-translation-mm T] [--head-rotation-deg D]
                        [--dropout-rate R] [--seed N] [--compare-clean]
                        [--retarget identity|eq6|both] [--target-scale SX,SY,SZ]
                        [--rigid-head-fit]
  facerelay-rig apply   --rig R.rig --take T.{c3d,trc} --out X.frvc [--neutral-frame N]
                        [--apply-head-pose] [--obj-every N DIR] [--mesh M.obj]
                        [--rig-units cm|mm|m] [--retarget identity|eq6]

build options (defaults in brackets):
  --ict                     the ICT-FaceKit head's options (ict_rig_build_options) [on when
                            the mesh has the ICT vertex count, 26,719]
  --band-width-key-edges X  eq. (5)'s d_ext in mean key edge angles [2]
  --smoothing N             eq. (1) smoothing sweeps of the weights [2]
  --no-lip-masks            let upper- and lower-lip key points move both lips
  --scale SX,SY,SZ          build on the mesh scaled by diag(SX, SY, SZ) about the centre of
                            its bounding box (a target of known proportions for eval's
                            --target-scale) [none]
  --jaw-markers A,B         the markers that carry the lower teeth, gums and tongue
                            [CHIN_C,LL_C with --ict]
  --jaw-hinge A,B|none      two markers whose line is parallel to the jaw's hinge, or none:
                            the jaw parts translate with the jaw markers' mean (a layout
                            without jaw-back markers, e.g. animface41) [JAW_R_BACK,JAW_L_BACK]

example correction (build only; beyond the paper, see example_correction.h):
  --examples DIR            learn a correction from the target's example poses: every
                            *.obj in DIR (vertices only, the mesh's vertex order), e.g. its
                            expression shapes; each example's motion is the OBJ minus the
                            examples' neutral (scaled with the mesh under --scale) [none]
  --examples-neutral N.obj  the pose the examples move from [the mesh]; for the ICT kit's
                            identity-independent shapes, its generic_neutral_mesh.obj
  --correction-rank N       basis shapes kept [16]
  --correction-ridge X      ridge of the marker-to-example regression, relative [0.01]

inspect writes, with per-vertex colours: sphere.ply (the parameterized positions, off-skin
  vertices at the centre), classes.ply (inside green, band edge orange, band corner
  magenta, unmoved grey), weight_<KEY>.ply per key point (or only --key NAME), lips.ply
  (upper blue, lower red, unclassified grey), lip_line.ply (upper arc blue, lower arc red,
  extensions yellow). It rebuilds the weights from mesh and layout with the build options.

eval scores the rig ("method") and the baselines nearest, rbf and biharmonic on the same
  frames: the take drives the actor (markers) and the target (ground truth). With
  --noise-mm, --head-motion, --dropout-rate or --retarget eq6|both every method runs
  through the runtime (Remapper: head stabilisation, gap filling), calibrated on the
  actor's neutral. JSON objects carry "retarget" and "markers" (exact, perturbed, clean).
  --frames N                score the first N frames only [all]
  --seed N                  seed of noise, dropouts and head motion [1]
  --head-translation-mm T   bound of the synthetic head travel per axis; implies
                            --head-motion [10]
  --head-rotation-deg D     bound of the synthetic yaw, pitch and roll; implies
                            --head-motion [10]
  --rigid-head-fit          on the runtime path, fit the head pose on the layout's rigid
                            markers only, not jointly with the rig's expression model
  --compare-clean           also score every method on the clean markers (same frames,
                            same runtime; named NAME_clean) and print perturbed / clean
  --retarget both           every method with eq. (6) on and off in one run, named
                            NAME_eq6 and NAME_identity [identity]
  --target-scale SX,SY,SZ   the target is --target scaled by A = diag(SX, SY, SZ) about its
                            bounding-box centre, its truth target + A·Σ w Δ; --rig must
                            be built with --scale SX,SY,SZ

apply calibrates on frame --neutral-frame [0] and writes every frame to an FRVC vertex
  cache (lost frames hold the previous output); --obj-every N DIR also writes every N-th
  frame as DIR/frame_NNNNNN.obj (faces from --mesh, else vertices only). The take's
  positions are converted to --rig-units [cm, the ICT kit's].
)";

constexpr std::size_t kIctVertexCount = 26719;

using facerelay::cli::parse_count;
using facerelay::cli::parse_number;
using facerelay::cli::UsageError;

using facerelay::cli::Options;

/// cli::parse_options for one command of this tool, where `--obj-every N DIR` (when in
/// `valued`) takes two values: DIR is passed on as `--obj-dir`, which is not an option of
/// its own.
Options parse_options(const std::vector<std::string>& args, std::vector<std::string> valued,
                      const std::vector<std::string>& flags) {
  if (std::find(valued.begin(), valued.end(), "--obj-every") == valued.end()) {
    return facerelay::cli::parse_options(args, valued, {}, flags);
  }
  std::vector<std::string> rewritten;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg == "--obj-dir" || arg.rfind("--obj-dir=", 0) == 0) {
      throw UsageError("unknown option '--obj-dir'");
    }
    rewritten.push_back(arg);
    const bool is_every = arg == "--obj-every";
    if (!is_every && arg.rfind("--obj-every=", 0) != 0) continue;
    if (is_every) {
      if (i + 1 >= args.size()) throw UsageError("option --obj-every needs a value");
      rewritten.push_back(args[++i]);
    }
    if (i + 1 >= args.size()) throw UsageError("option --obj-every needs N and DIR");
    rewritten.push_back("--obj-dir=" + args[++i]);
  }
  valued.push_back("--obj-dir");
  return facerelay::cli::parse_options(rewritten, valued, {}, flags);
}

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

const std::vector<std::string> kBuildValued = {"--band-width-key-edges", "--smoothing", "--scale",
                                               "--jaw-markers", "--jaw-hinge"};
const std::vector<std::string> kBuildFlags = {"--ict", "--no-lip-masks"};
const std::vector<std::string> kCorrectionValued = {"--examples", "--examples-neutral",
                                                    "--correction-rank", "--correction-ridge"};

/// The example correction's options of a build command line.
struct CorrectionChoices {
  std::optional<fs::path> examples;  ///< --examples DIR
  std::optional<fs::path> neutral;   ///< --examples-neutral (default: the mesh)
  ExampleCorrectionOptions fit;
};

CorrectionChoices correction_choices(const Options& options) {
  CorrectionChoices c;
  if (options.has("--examples")) c.examples = options.value("--examples");
  for (const char* option : {"--examples-neutral", "--correction-rank", "--correction-ridge"}) {
    if (options.has(option) && !c.examples) {
      throw UsageError(std::string("option ") + option + " needs --examples");
    }
  }
  if (options.has("--examples-neutral")) c.neutral = options.value("--examples-neutral");
  if (options.has("--correction-rank")) {
    const std::uint64_t n = parse_count("--correction-rank", options.value("--correction-rank"));
    if (n == 0 || n > 1024) throw UsageError("option --correction-rank takes 1 to 1024");
    c.fit.rank = static_cast<std::uint32_t>(n);
  }
  if (options.has("--correction-ridge")) {
    const double x = parse_number("--correction-ridge", options.value("--correction-ridge"));
    if (!(x > 0.0)) throw UsageError("option --correction-ridge needs a positive number");
    c.fit.ridge = x;
  }
  return c;
}

/// The example motions of --examples: each *.obj of the folder (by name) minus the
/// neutral, scaled by `scale` when given. Prints nothing; names the offending file.
std::vector<Vertices> read_example_motions(const CorrectionChoices& c, const Vertices& mesh_rest,
                                           const std::optional<Eigen::Vector3d>& scale,
                                           std::vector<std::string>& names) {
  if (!fs::is_directory(*c.examples)) {
    throw InvalidInputError("build: --examples " + c.examples->string() + " is not a folder");
  }
  std::vector<fs::path> files;
  for (const fs::directory_entry& entry : fs::directory_iterator(*c.examples)) {
    if (entry.is_regular_file() && entry.path().extension() == ".obj")
      files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    throw InvalidInputError("build: --examples " + c.examples->string() + " holds no .obj file");
  }
  const Vertices neutral = c.neutral ? read_obj_vertices(*c.neutral) : mesh_rest;
  if (neutral.rows() != mesh_rest.rows()) {
    throw InvalidInputError("build: --examples-neutral " + c.neutral->string() + " has " +
                            std::to_string(neutral.rows()) + " vertices, the mesh " +
                            std::to_string(mesh_rest.rows()));
  }
  std::vector<Vertices> motions;
  for (const fs::path& file : files) {
    Vertices d = read_obj_vertices(file);
    if (d.rows() != neutral.rows()) {
      throw InvalidInputError("build: example " + file.string() + " has " +
                              std::to_string(d.rows()) + " vertices, the mesh " +
                              std::to_string(neutral.rows()));
    }
    d -= neutral;
    if (scale) d = d * scale->asDiagonal();
    motions.push_back(std::move(d));
    names.push_back(file.stem().string());
  }
  return motions;
}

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

Eigen::Vector3d parse_scale(const std::string& option, const std::string& text);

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

/// The build options for a mesh of `vertex_count` vertices, and a line saying which.
RigBuildOptions build_options(const BuildChoices& c, std::size_t vertex_count,
                              std::string& description) {
  const bool is_ict = c.is_ict_forced || vertex_count == kIctVertexCount;
  RigBuildOptions o = is_ict ? ict_rig_build_options() : RigBuildOptions{};
  if (c.is_ict_forced) {
    description = "ICT head (ict_rig_build_options, --ict)";
  } else if (is_ict) {
    description = "ICT head (ict_rig_build_options: the mesh has the ICT vertex count 26,719)";
  } else {
    description = "generic (every hole capped, off-skin parts follow the nearest skin vertex)";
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
  std::snprintf(line, sizeof line, "; band %g key edges, smoothing %d, lip masks %s",
                o.band.width_in_key_edges, o.smoothing_iterations,
                o.apply_lip_masks ? "on" : "off");
  description += line;
  return o;
}

/// Prints fold count, vertex classes, rows and build time per step.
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

int run_build(const std::vector<std::string>& args) {
  std::vector<std::string> valued = {"--mesh", "--layout", "--out"};
  valued.insert(valued.end(), kBuildValued.begin(), kBuildValued.end());
  valued.insert(valued.end(), kCorrectionValued.begin(), kCorrectionValued.end());
  const Options options = parse_options(args, valued, kBuildFlags);
  const fs::path mesh_path = options.required("build", "--mesh");
  const fs::path layout_path = options.required("build", "--layout");
  const fs::path out_path = options.required("build", "--out");
  const BuildChoices choices = build_choices(options);
  const CorrectionChoices correction = correction_choices(options);

  Clock::time_point start = Clock::now();
  PolygonMesh mesh = read_obj(mesh_path);
  if (choices.scale) mesh.V = scaled_identity(mesh.V, *choices.scale);
  const MarkerLayout layout = read_marker_layout(layout_path);
  const double read_s = seconds_since(start);
  std::string description;
  const RigBuildOptions build = build_options(choices, mesh.vertex_count(), description);
  const BuildResult result = build_weights(mesh, layout, build);
  start = Clock::now();
  Rig rig =
      make_rig(mesh, layout, result, mesh_path.stem().string(), rig_build_options_summary(build));
  std::vector<std::string> example_names;
  double fit_s = 0.0;
  if (correction.examples) {
    const Clock::time_point fit_start = Clock::now();
    const std::vector<Vertices> motions =
        read_example_motions(correction, mesh.V, choices.scale, example_names);
    rig.correction = fit_example_correction(rig.W, rig.marker_vertices, motions, correction.fit);
    fit_s = seconds_since(fit_start);
  }
  if (out_path.has_parent_path()) fs::create_directories(out_path.parent_path());
  write_rig(out_path, rig);
  const double write_s = seconds_since(start);

  std::printf("build %s -> %s\n", mesh_path.string().c_str(), out_path.string().c_str());
  std::printf("  mesh         %zu vertices, %zu faces\n", mesh.vertex_count(), mesh.face_count());
  if (choices.scale) {
    std::printf("  scaled       by diag(%g, %g, %g) about its bounding-box centre (--scale)\n",
                (*choices.scale)[0], (*choices.scale)[1], (*choices.scale)[2]);
  }
  std::printf("  layout       %s: %zu markers, %zu key triangles%s\n", layout.name.c_str(),
              layout.markers.size(), static_cast<std::size_t>(result.key_triangles.rows()),
              layout.key_triangles.empty() ? " (automatic: spherical Delaunay, pruned)" : "");
  std::printf("  options      %s\n", description.c_str());
  print_build_summary(result);
  if (correction.examples) {
    std::printf("  correction   %s (%s .. %s); fit %.3f s\n",
                example_correction_summary(rig.correction).c_str(), example_names.front().c_str(),
                example_names.back().c_str(), fit_s);
  } else {
    std::printf("  correction   none (no --examples: the paper's method alone)\n");
  }
  std::printf("  io time      read %.3f s, compile and write %.3f s (%ju bytes)\n", read_s, write_s,
              static_cast<std::uintmax_t>(fs::file_size(out_path)));
  return 0;
}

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

int run_inspect(const std::vector<std::string>& args) {
  std::vector<std::string> valued = {"--rig", "--mesh", "--layout", "--out", "--key"};
  valued.insert(valued.end(), kBuildValued.begin(), kBuildValued.end());
  const Options options = parse_options(args, valued, kBuildFlags);
  const fs::path rig_path = options.required("inspect", "--rig");
  const fs::path mesh_path = options.required("inspect", "--mesh");
  const fs::path layout_path = options.required("inspect", "--layout");
  const fs::path out_dir = options.required("inspect", "--out");
  const BuildChoices choices = build_choices(options);

  const Rig rig = read_rig(rig_path);
  PolygonMesh mesh = read_obj(mesh_path);
  if (choices.scale) mesh.V = scaled_identity(mesh.V, *choices.scale);
  const MarkerLayout layout = read_marker_layout(layout_path);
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
  std::string description;
  const RigBuildOptions build = build_options(choices, mesh.vertex_count(), description);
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
  std::printf("  correction   %s\n", example_correction_summary(rig.correction).c_str());
  std::printf("  rebuilt      %s\n", description.c_str());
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

/// The figures of `a` as the eval JSON object, named `method`, with `extra` (a JSON
/// fragment `"key": value, …`, or empty) appended as further fields.
std::string json_object(const Accuracy& a, const std::string& method, const std::string& extra) {
  Accuracy named = a;
  named.method = method;
  std::string object = named.to_json();
  if (!extra.empty() && !object.empty() && object.back() == '}') {
    object.pop_back();
    object += "," + extra + "}";
  }
  return object;
}

/// The names eval reports the baselines under.
std::string report_name(const std::string& baseline) {
  return baseline == "nearest_marker" ? "nearest" : baseline;
}

/// The diagonal of an anisotropic scale written "sx,sy,sz", each factor positive.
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

/// Which retargeting eval runs the maps with: one of them, or both in the same run.
enum class RetargetChoice { identity, eq6, both };

RetargetChoice parse_retarget_choice(const std::string& text) {
  if (text == "identity") return RetargetChoice::identity;
  if (text == "eq6") return RetargetChoice::eq6;
  if (text == "both") return RetargetChoice::both;
  throw UsageError("option --retarget takes identity, eq6 or both, got '" + text + "'");
}

const char* retarget_name(Retarget r) { return r == Retarget::eq6 ? "eq6" : "identity"; }

/// One line of eval's report: a linear map, on the perturbed markers or the clean
/// reference, exactly (m = markers − actor neutral) or through its own Remapper.
struct Scorer {
  std::string name;     ///< the JSON "method"
  std::size_t map = 0;  ///< index into the maps
  Retarget retarget = Retarget::identity;
  bool is_perturbed = true;          ///< false: the clean reference of --compare-clean
  std::optional<Remapper> remapper;  ///< the runtime path; empty on the exact path
  AccuracyAccumulator accumulator;
};

/// What the perturbations did to the markers on the scored frames, measured against the
/// clean take: the check that the options perturb by the stated amounts.
struct PerturbationMeasure {
  double noise_sum_squares = 0.0;  ///< Σ |p − pose · c|² over valid samples, cm²
  std::size_t valid_samples = 0;
  std::size_t samples = 0;          ///< marker samples of the scored frames
  double max_translation_mm = 0.0;  ///< largest |component| of the pivot's travel
  double max_rotation_deg = 0.0;    ///< largest |yaw|, |pitch| or |roll|

  double noise_rms_mm() const {
    return valid_samples ? 10.0 * std::sqrt(noise_sum_squares / (3.0 * valid_samples)) : 0.0;
  }
  double dropout_fraction() const {
    return samples ? 1.0 - static_cast<double>(valid_samples) / static_cast<double>(samples) : 0.0;
  }
  /// Adds one pose: R = Ry(yaw) Rx(pitch) Rz(roll) about the pivot, then d (face_kit.h).
  void add_pose(const Eigen::Isometry3d& pose, const Eigen::Vector3d& pivot) {
    const Eigen::Matrix3d R = pose.linear();
    const Eigen::Vector3d d = pose * pivot - pivot;
    max_translation_mm = std::max(max_translation_mm, 10.0 * d.cwiseAbs().maxCoeff());
    const double pitch = std::asin(std::clamp(-R(1, 2), -1.0, 1.0));
    const double yaw = std::atan2(R(0, 2), R(2, 2));
    const double roll = std::atan2(R(1, 0), R(1, 1));
    const double most = std::max({std::abs(yaw), std::abs(pitch), std::abs(roll)});
    max_rotation_deg = std::max(max_rotation_deg, most * 180.0 / std::numbers::pi);
  }
};

/// How far the HeadStabilizer's fitted poses are from the true ones: the rotation angle
/// of R_fit R_trueᵀ and the distance between the two images of the pivot.
struct PoseError {
  double sum_squared_deg = 0.0;
  double max_deg = 0.0;
  double sum_squared_mm = 0.0;
  double max_mm = 0.0;
  std::size_t frames = 0;

  void add(const RigidTransform& fit, const Eigen::Isometry3d& truth,
           const Eigen::Vector3d& pivot) {
    const Eigen::Matrix3d E = fit.R * truth.linear().transpose();
    const double deg =
        std::acos(std::clamp(0.5 * (E.trace() - 1.0), -1.0, 1.0)) * 180.0 / std::numbers::pi;
    const double mm = 10.0 * (fit.apply(pivot) - truth * pivot).norm();
    sum_squared_deg += deg * deg;
    sum_squared_mm += mm * mm;
    max_deg = std::max(max_deg, deg);
    max_mm = std::max(max_mm, mm);
    ++frames;
  }
  double rms_deg() const { return frames ? std::sqrt(sum_squared_deg / frames) : 0.0; }
  double rms_mm() const { return frames ? std::sqrt(sum_squared_mm / frames) : 0.0; }
};

int run_eval(const std::vector<std::string>& args) {
  const Options options =
      parse_options(args,
                    {"--rig", "--kit", "--layout", "--actor", "--target", "--take", "--json",
                     "--frames", "--noise-mm", "--dropout-rate", "--seed", "--retarget",
                     "--head-translation-mm", "--head-rotation-deg", "--target-scale"},
                    {"--head-motion", "--compare-clean", "--rigid-head-fit"});
  const fs::path rig_path = options.required("eval", "--rig");
  const fs::path kit_path = options.required("eval", "--kit");
  const fs::path layout_path = options.required("eval", "--layout");
  const fs::path actor_path = options.required("eval", "--actor");
  const fs::path target_path = options.required("eval", "--target");
  const fs::path take_path = options.required("eval", "--take");
  const fs::path json_path = options.required("eval", "--json");
  EvaluationOptions evaluation;
  if (options.has("--frames")) {
    evaluation.frame_count = parse_count("--frames", options.value("--frames"));
    if (evaluation.frame_count == 0) throw UsageError("option --frames needs at least 1");
  }
  SynthOptions synth_options;
  if (options.has("--noise-mm")) {
    synth_options.noise_mm = parse_number("--noise-mm", options.value("--noise-mm"));
    if (synth_options.noise_mm < 0.0) throw UsageError("option --noise-mm must be >= 0");
  }
  if (options.has("--dropout-rate")) {
    synth_options.dropout_rate = parse_number("--dropout-rate", options.value("--dropout-rate"));
    if (synth_options.dropout_rate < 0.0 || synth_options.dropout_rate >= 1.0)
      throw UsageError("option --dropout-rate must be in [0, 1)");
  }
  if (options.has("--seed")) synth_options.seed = parse_count("--seed", options.value("--seed"));
  if (options.has("--head-motion")) synth_options.head_motion = HeadMotion::Synthetic;
  for (const auto& [name, bound] :
       {std::pair<std::string, double*>{"--head-translation-mm",
                                        &synth_options.head_translation_mm},
        std::pair<std::string, double*>{"--head-rotation-deg", &synth_options.head_rotation_deg}}) {
    if (!options.has(name)) continue;
    *bound = parse_number(name, options.value(name));
    if (*bound < 0.0) throw UsageError("option " + name + " must be >= 0");
    synth_options.head_motion = HeadMotion::Synthetic;
  }
  RetargetChoice retarget_choice = RetargetChoice::identity;
  if (options.has("--retarget"))
    retarget_choice = parse_retarget_choice(options.value("--retarget"));
  std::optional<Eigen::Vector3d> target_scale;
  if (options.has("--target-scale"))
    target_scale = parse_scale("--target-scale", options.value("--target-scale"));
  const bool is_perturbed = synth_options.noise_mm > 0.0 || synth_options.dropout_rate > 0.0 ||
                            synth_options.head_motion != HeadMotion::None;
  const bool is_runtime = is_perturbed || retarget_choice != RetargetChoice::identity;
  const bool compare_clean = options.has("--compare-clean");
  if (compare_clean && !is_perturbed) {
    throw UsageError(
        "option --compare-clean needs a perturbation (--noise-mm, --head-motion or "
        "--dropout-rate)");
  }

  Clock::time_point start = Clock::now();
  const FaceModel model(kit_path);
  const MarkerLayout layout = read_marker_layout(layout_path);
  const Vertices actor = read_obj_vertices(actor_path);
  PolygonMesh target = read_obj(target_path);
  if (target_scale) target.V = scaled_identity(target.V, *target_scale);
  const Take take = read_live_link_csv(take_path);
  auto rig = std::make_shared<Rig>(read_rig(rig_path));
  const double load_s = seconds_since(start);

  // The rig must be the target's and the layout's.
  const std::string who = "eval: rig '" + rig_path.string() + "'";
  if (rig->vertex_count != target.vertex_count()) {
    throw InvalidInputError(who + " has " + std::to_string(rig->vertex_count) +
                            " vertices, target '" + target_path.string() + "' " +
                            std::to_string(target.vertex_count()));
  }
  if (rig->marker_names.size() != layout.markers.size()) {
    throw InvalidInputError(who + " has " + std::to_string(rig->marker_names.size()) +
                            " markers, layout '" + layout.name + "' " +
                            std::to_string(layout.markers.size()));
  }
  for (std::size_t k = 0; k < layout.markers.size(); ++k) {
    if (rig->marker_names[k] != layout.markers[k].name) {
      throw InvalidInputError(who + " marker " + std::to_string(k) + " is '" +
                              rig->marker_names[k] + "', layout's '" + layout.markers[k].name +
                              "'");
    }
  }
  double rest_difference = 0.0;
  for (Eigen::Index v = 0; v < target.V.rows(); ++v) {
    for (int c = 0; c < 3; ++c) {
      rest_difference =
          std::max(rest_difference,
                   std::abs(static_cast<double>(rig->rest[static_cast<std::size_t>(3 * v + c)]) -
                            target.V(v, c)));
    }
  }
  if (rest_difference > 1e-4) {
    throw InvalidInputError(who + " was not built on target '" + target_path.string() + "'" +
                            (target_scale ? " scaled by --target-scale (build it with the same "
                                            "factors as --scale)"
                                          : "") +
                            ": rest positions differ by up to " + std::to_string(rest_difference));
  }

  start = Clock::now();
  std::vector<LinearMap> maps;
  maps.push_back({"method", Eigen::MatrixXd(to_sparse(rig->W))});
  for (LinearMap& baseline : baseline_maps(target, layout)) {
    baseline.method = report_name(baseline.method);
    maps.push_back(std::move(baseline));
  }
  const double baselines_s = seconds_since(start);

  start = Clock::now();
  // Only the vertices the figures read are predicted and compared: the skin, narrow face
  // and lip vertices are the first `S` (11,248 on the ICT topology, of 26,719).
  const AccuracyOptions& accuracy = evaluation.accuracy;
  const Eigen::Index S = 1 + std::max({accuracy.narrow.last, accuracy.skin.last,
                                       accuracy.upper_lip_vertex, accuracy.lower_lip_vertex});
  const Vertices target_rows = target.V.topRows(S);
  // Mostly-zero maps (the method, nearest marker) multiply as sparse rows.
  std::vector<Eigen::SparseMatrix<double, Eigen::RowMajor>> sparse(maps.size());
  using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  std::vector<RowMajorMatrix> dense(maps.size());
  std::vector<std::uint8_t> is_sparse(maps.size(), 0);
  if (!is_runtime) {
    for (std::size_t i = 0; i < maps.size(); ++i) {
      const Eigen::MatrixXd top = maps[i].W.topRows(S);
      if (i == 0 || (top.array() != 0.0).count() < top.size() / 5) {  // the method: always
        sparse[i] = top.sparseView();
        is_sparse[i] = 1;
      } else {
        dense[i] = top;
      }
    }
  }

  // The perturbed take, and the clean one it is measured against (same frames, same
  // expressions: only the perturbations differ).
  const SynthResult synthesised = synth(model, layout, actor, take, synth_options);
  const Take& markers = synthesised.markers;
  std::optional<SynthResult> clean;
  if (is_perturbed) clean = synth(model, layout, actor, take, SynthOptions{});
  // The truth S_f = target + A Σ_e w_e Δ_e on the first S vertices (GroundTruth's sum as
  // one product with the deltas' first 3·S rows; A = diag(--target-scale) or I).
  const ExpressionTrack& track = synthesised.expressions;
  const Eigen::MatrixXd deltas = model.deltas().topRows(3 * S).cast<double>();
  const Eigen::Vector3d motion_scale = target_scale.value_or(Eigen::Vector3d::Ones());
  const std::size_t K = layout.markers.size();
  Eigen::Matrix<double, Eigen::Dynamic, 3> rest_markers(K, 3);
  std::vector<Eigen::Vector3d> neutral(K);
  for (std::size_t k = 0; k < K; ++k) {
    neutral[k] = actor.row(layout.markers[k].vertex).transpose();
    rest_markers.row(static_cast<Eigen::Index>(k)) = neutral[k].transpose();
  }

  // The scorers: every map, with each retargeting asked for, on the perturbed markers
  // and (--compare-clean) on the clean ones. On the runtime path each has a Remapper of
  // the same rig with its own W, calibrated on the actor's exact neutral.
  std::vector<Retarget> retargets;
  if (retarget_choice != RetargetChoice::identity) retargets.push_back(Retarget::eq6);
  if (retarget_choice != RetargetChoice::eq6) retargets.push_back(Retarget::identity);
  std::vector<std::shared_ptr<const Rig>> map_rigs;
  for (const LinearMap& map : maps) {
    if (!is_runtime) break;
    if (map.method == "method") {
      map_rigs.push_back(rig);
      continue;
    }
    auto copy = std::make_shared<Rig>(*rig);
    copy->W = weight_matrix(Eigen::SparseMatrix<double, Eigen::RowMajor>(map.W.sparseView()));
    // A baseline is its weights alone, with the same runtime: the rig's marker model
    // (the expression-aware head fit) stays, the vertex correction goes.
    ExampleCorrection model_only;
    model_only.marker_count = rig->correction.marker_count;
    model_only.marker_model = rig->correction.marker_model;
    copy->correction = std::move(model_only);
    map_rigs.push_back(copy);
  }
  std::vector<Scorer> scorers;
  for (std::size_t i = 0; i < maps.size(); ++i) {
    for (const Retarget r : retargets) {
      for (const bool perturbed : {true, false}) {
        if (!perturbed && !compare_clean) continue;
        std::string name = maps[i].method;
        if (retarget_choice == RetargetChoice::both) name += std::string("_") + retarget_name(r);
        if (!perturbed) name += "_clean";
        Scorer scorer{
            name, i, r, perturbed, std::nullopt, AccuracyAccumulator(target_rows, accuracy)};
        if (is_runtime) {
          RemapperOptions remapper_options;
          remapper_options.retarget = r;
          remapper_options.expression_aware_head_fit = !options.has("--rigid-head-fit");
          scorer.remapper.emplace(map_rigs[i], remapper_options);
          scorer.remapper->calibrate(neutral);
        }
        scorers.push_back(std::move(scorer));
      }
    }
  }

  const std::size_t frames = markers.frame_count();
  const std::size_t end =
      evaluation.frame_count == 0 ? frames : std::min(frames, evaluation.frame_count);
  std::vector<Eigen::Vector3d> frame(K), clean_frame(K);
  std::vector<std::uint8_t> validity(K), clean_validity(K);
  std::vector<float> out(3 * static_cast<std::size_t>(rig->vertex_count));
  std::vector<float> correction_motion(3 * K), correction_z(rig->correction.rank);
  Eigen::Matrix<double, Eigen::Dynamic, 3> motion(K, 3);
  Vertices true_rows(S, 3), predicted(S, 3);
  Eigen::VectorXd true_flat(3 * S);
  std::size_t filled = 0, pose_holds = 0;
  PerturbationMeasure measure;
  PoseError perturbed_pose_error, clean_pose_error;  // of the method's Remappers
  const Eigen::Isometry3d still = Eigen::Isometry3d::Identity();
  for (std::size_t f = 0; f < end; ++f) {
    if (markers.frame_valid[f] == 0) continue;
    bool is_complete = true;
    for (std::size_t k = 0; k < K; ++k) {
      frame[k] = markers.position(f, k);
      validity[k] = markers.is_valid(f, k) ? 1 : 0;
      is_complete = is_complete && validity[k];
    }
    // The exact path scores complete frames only, as evaluate_linear_maps does; the
    // runtime fills the gaps.
    if (!is_runtime && !is_complete) continue;
    if (track.frame_valid[f] == 0) continue;
    if (clean) {
      const Eigen::Isometry3d& pose = synthesised.head_poses[f];
      measure.add_pose(pose, synthesised.pivot);
      for (std::size_t k = 0; k < K; ++k) {
        clean_frame[k] = clean->markers.position(f, k);
        clean_validity[k] = clean->markers.is_valid(f, k) ? 1 : 0;
        ++measure.samples;
        if (validity[k] == 0 || clean_validity[k] == 0) continue;
        ++measure.valid_samples;
        measure.noise_sum_squares += (frame[k] - pose * clean_frame[k]).squaredNorm();
      }
    }
    const std::span<const double> w = track.frame(f);
    true_flat.noalias() =
        deltas * Eigen::Map<const Eigen::VectorXd>(w.data(), static_cast<Eigen::Index>(w.size()));
    true_rows = Eigen::Map<const Vertices>(true_flat.data(), S, 3);
    for (int c = 0; c < 3; ++c) true_rows.col(c) *= motion_scale[c];
    true_rows += target_rows;
    if (!is_runtime) {
      for (std::size_t k = 0; k < K; ++k)
        motion.row(static_cast<Eigen::Index>(k)) =
            frame[k].transpose() - rest_markers.row(static_cast<Eigen::Index>(k));
    }
    for (std::size_t s = 0; s < scorers.size(); ++s) {
      Scorer& scorer = scorers[s];
      const std::size_t i = scorer.map;
      if (scorer.remapper) {
        const FrameResult r = scorer.is_perturbed
                                  ? scorer.remapper->apply(frame, validity, out)
                                  : scorer.remapper->apply(clean_frame, clean_validity, out);
        if (s == 0) {
          filled += static_cast<std::size_t>(r.filled);
          pose_holds += r.head_fit_ok ? 0 : 1;
        }
        if (scorer.map == 0 && scorer.retarget == scorers[0].retarget) {
          if (scorer.is_perturbed) {
            perturbed_pose_error.add(r.head_pose, synthesised.head_poses[f], synthesised.pivot);
          } else {
            clean_pose_error.add(r.head_pose, still, synthesised.pivot);
          }
        }
        for (Eigen::Index v = 0; v < S; ++v) {
          for (int c = 0; c < 3; ++c) predicted(v, c) = out[static_cast<std::size_t>(3 * v + c)];
        }
      } else if (is_sparse[i]) {
        predicted.noalias() = sparse[i] * motion;
        predicted += target_rows;
        if (i == 0 && !rig->correction.empty()) {
          // The method's example correction, as the runtime adds it (float, after W).
          for (std::size_t k = 0; k < K; ++k) {
            for (int c = 0; c < 3; ++c) {
              correction_motion[3 * k + static_cast<std::size_t>(c)] =
                  static_cast<float>(motion(static_cast<Eigen::Index>(k), c));
            }
          }
          std::fill(out.begin(), out.end(), 0.0f);
          rig->correction.apply(correction_motion, correction_z, out);
          for (Eigen::Index v = 0; v < S; ++v) {
            for (int c = 0; c < 3; ++c) predicted(v, c) += out[static_cast<std::size_t>(3 * v + c)];
          }
        }
      } else {
        // Row-by-row dot products: a blocked product would repack #S by #K every frame.
        predicted.noalias() = dense[i].lazyProduct(motion);
        predicted += target_rows;
      }
      scorer.accumulator.add_frame(predicted, true_rows);
    }
  }
  std::vector<Accuracy> results;
  for (const Scorer& scorer : scorers) results.push_back(scorer.accumulator.result(scorer.name));
  const double evaluate_s = seconds_since(start);

  // The clean reference of each perturbed scorer (--compare-clean).
  const auto clean_of = [&](std::size_t s) -> std::optional<std::size_t> {
    for (std::size_t t = 0; t < scorers.size(); ++t) {
      if (!scorers[t].is_perturbed && scorers[t].map == scorers[s].map &&
          scorers[t].retarget == scorers[s].retarget)
        return t;
    }
    return std::nullopt;
  };
  const auto ratio = [](double a, double b) { return b > 0.0 ? a / b : 0.0; };

  std::string json = "[\n";
  for (std::size_t s = 0; s < scorers.size(); ++s) {
    std::string extra = std::string("\"retarget\":\"") + retarget_name(scorers[s].retarget) +
                        "\",\"markers\":\"" +
                        (!is_perturbed             ? "exact"
                         : scorers[s].is_perturbed ? "perturbed"
                                                   : "clean") +
                        "\"";
    if (const auto c = clean_of(s); c && scorers[s].is_perturbed) {
      const Accuracy& a = results[s];
      const Accuracy& b = results[*c];
      char line[320];
      std::snprintf(line, sizeof line,
                    ",\"ratio_to_clean\":{\"rel_rms_narrow\":%.6g,\"rel_rms_skin\":%.6g,"
                    "\"p95_mm\":%.6g,\"lip_gap_p95_mm\":%.6g}",
                    ratio(a.rel_rms_narrow, b.rel_rms_narrow),
                    ratio(a.rel_rms_skin, b.rel_rms_skin), ratio(a.p95_mm, b.p95_mm),
                    ratio(a.lip_gap_p95_mm, b.lip_gap_p95_mm));
      extra += line;
    }
    json += "  " + json_object(results[s], scorers[s].name, extra) +
            (s + 1 < results.size() ? ",\n" : "\n");
  }
  json += "]\n";
  if (json_path.has_parent_path()) fs::create_directories(json_path.parent_path());
  std::ofstream file(json_path, std::ios::binary);
  file << json;
  file.close();
  if (!file) throw IoError("eval: cannot write '" + json_path.string() + "'");

  std::printf("eval %s on %s: actor %s, target %s\n", rig_path.filename().string().c_str(),
              take_path.filename().string().c_str(), actor_path.filename().string().c_str(),
              target_path.filename().string().c_str());
  std::printf("  correction   method: %s; baselines: none%s\n",
              example_correction_summary(rig->correction).c_str(),
              rig->correction.marker_model.empty() || !is_runtime
                  ? ""
                  : " (the same expression-aware head fit as the method)");
  if (target_scale) {
    std::printf(
        "  target       scaled by A = diag(%g, %g, %g) about its bounding-box centre; truth "
        "target + A·Σ w Δ\n",
        (*target_scale)[0], (*target_scale)[1], (*target_scale)[2]);
  }
  const std::string retarget_text = retarget_choice == RetargetChoice::both  ? "eq6 and identity"
                                    : retarget_choice == RetargetChoice::eq6 ? "eq6"
                                                                             : "identity";
  if (is_runtime) {
    char head[96] = "none";
    if (synth_options.head_motion == HeadMotion::Synthetic) {
      std::snprintf(head, sizeof head, "synthetic (bounds %g mm, %g deg)",
                    synth_options.head_translation_mm, synth_options.head_rotation_deg);
    }
    std::printf(
        "  path         runtime (Remapper, retarget %s): noise %g mm, head motion %s, dropout "
        "rate %g, seed %llu; %zu markers filled, %zu frames held the previous head pose\n",
        retarget_text.c_str(), synth_options.noise_mm, head, synth_options.dropout_rate,
        static_cast<unsigned long long>(synth_options.seed), filled, pose_holds);
  } else {
    std::printf(
        "  path         exact markers, m = markers - actor neutral (as evaluate_linear_maps)\n");
  }
  if (is_perturbed) {
    std::printf(
        "  measured     on the scored frames: noise %.3f mm rms per axis, head travel up to "
        "%.3f mm per axis and %.3f deg per angle, %.2f%% of marker samples dropped\n",
        measure.noise_rms_mm(), measure.max_translation_mm, measure.max_rotation_deg,
        100.0 * measure.dropout_fraction());
  }
  if (perturbed_pose_error.frames) {
    std::printf(
        "  head fit     fitted vs true pose (method's Remapper), rotation rms %.3f / max %.3f "
        "deg, pivot rms %.3f / max %.3f mm",
        perturbed_pose_error.rms_deg(), perturbed_pose_error.max_deg, perturbed_pose_error.rms_mm(),
        perturbed_pose_error.max_mm);
    if (clean_pose_error.frames) {
      std::printf("; on the clean markers (true pose still) %.3f / %.3f deg, %.3f / %.3f mm",
                  clean_pose_error.rms_deg(), clean_pose_error.max_deg, clean_pose_error.rms_mm(),
                  clean_pose_error.max_mm);
    }
    std::printf("\n");
  }
  std::printf("  %-26s %7s %15s %13s %8s %8s %15s %15s\n", "method", "frames", "rel_rms_narrow",
              "rel_rms_skin", "p95_mm", "max_mm", "lip_gap_p50_mm", "lip_gap_p95_mm");
  for (std::size_t s = 0; s < results.size(); ++s) {
    const Accuracy& a = results[s];
    std::printf("  %-26s %7zu %15.4f %13.4f %8.3f %8.3f %15.3f %15.3f\n", scorers[s].name.c_str(),
                a.frames, a.rel_rms_narrow, a.rel_rms_skin, a.p95_mm, a.max_mm, a.lip_gap_p50_mm,
                a.lip_gap_p95_mm);
  }
  // The method against the best baseline of the same retargeting and markers.
  for (std::size_t s = 0; s < scorers.size(); ++s) {
    if (scorers[s].map != 0) continue;
    double best_baseline = std::numeric_limits<double>::infinity();
    std::string best_name;
    for (std::size_t t = 0; t < scorers.size(); ++t) {
      if (scorers[t].map == 0 || scorers[t].retarget != scorers[s].retarget ||
          scorers[t].is_perturbed != scorers[s].is_perturbed)
        continue;
      if (results[t].rel_rms_narrow < best_baseline) {
        best_baseline = results[t].rel_rms_narrow;
        best_name = scorers[t].name;
      }
    }
    std::printf(
        "  %s / best baseline (%s) narrow rel RMS: %.3f (target <= 0.75); lip gap p95 %.2f "
        "mm (target < 4)\n",
        scorers[s].name.c_str(), best_name.c_str(), results[s].rel_rms_narrow / best_baseline,
        results[s].lip_gap_p95_mm);
  }
  if (retarget_choice == RetargetChoice::both) {
    for (std::size_t s = 0; s < scorers.size(); ++s) {
      if (scorers[s].retarget != Retarget::eq6) continue;
      for (std::size_t t = 0; t < scorers.size(); ++t) {
        if (scorers[t].retarget != Retarget::identity || scorers[t].map != scorers[s].map ||
            scorers[t].is_perturbed != scorers[s].is_perturbed)
          continue;
        const Accuracy& a = results[s];
        const Accuracy& b = results[t];
        std::printf(
            "  eq. (6)      %s on / off: narrow %.4f / %.4f, skin %.4f / %.4f, p95 %.3f / %.3f "
            "mm, lip gap p95 %.3f / %.3f mm\n",
            maps[scorers[s].map].method.c_str(), a.rel_rms_narrow, b.rel_rms_narrow, a.rel_rms_skin,
            b.rel_rms_skin, a.p95_mm, b.p95_mm, a.lip_gap_p95_mm, b.lip_gap_p95_mm);
      }
    }
  }
  for (std::size_t s = 0; s < scorers.size(); ++s) {
    const auto c = clean_of(s);
    if (!c || !scorers[s].is_perturbed) continue;
    const Accuracy& a = results[s];
    const Accuracy& b = results[*c];
    std::printf(
        "  robustness   %s perturbed / clean: narrow %.3f, skin %.3f, p95 %.3f, lip gap p95 "
        "%.3f (target <= 1.3)\n",
        scorers[s].name.c_str(), ratio(a.rel_rms_narrow, b.rel_rms_narrow),
        ratio(a.rel_rms_skin, b.rel_rms_skin), ratio(a.p95_mm, b.p95_mm),
        ratio(a.lip_gap_p95_mm, b.lip_gap_p95_mm));
  }
  std::printf("  time         load %.2f s, baselines %.2f s, evaluate %.2f s\n", load_s,
              baselines_s, evaluate_s);
  std::printf("  json         %s\n", json_path.string().c_str());
  return 0;
}

/// Streams an FRVC vertex cache (little-endian: "FRVC", uint32 version 1, uint32 frame
/// count, uint32 vertex count, float64 rate in Hz, then float32 x, y, z per vertex per
/// frame), frame after frame, without holding the take's frames.
class FrvcWriter {
 public:
  FrvcWriter(const fs::path& path, std::uint32_t frames, std::uint32_t vertices, double rate_hz)
      : path_(path), file_(path, std::ios::binary) {
    static_assert(std::endian::native == std::endian::little,
                  "FRVC is little-endian; this writer copies host bytes");
    if (!file_) throw IoError("apply: cannot open '" + path.string() + "' for writing");
    const std::uint32_t version = 1;
    file_.write("FRVC", 4);
    write_bytes(&version, sizeof version);
    write_bytes(&frames, sizeof frames);
    write_bytes(&vertices, sizeof vertices);
    write_bytes(&rate_hz, sizeof rate_hz);
  }
  void write_frame(std::span<const float> xyz) {
    write_bytes(xyz.data(), xyz.size() * sizeof(float));
  }
  void close() {
    file_.close();
    if (!file_) throw IoError("apply: cannot write '" + path_.string() + "'");
  }

 private:
  void write_bytes(const void* data, std::size_t size) {
    file_.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  fs::path path_;
  std::ofstream file_;
};

Units parse_units(const std::string& text) {
  if (text == "mm") return Units::Millimetres;
  if (text == "cm") return Units::Centimetres;
  if (text == "m") return Units::Metres;
  throw UsageError("option --rig-units takes mm, cm or m, got '" + text + "'");
}

int run_apply(const std::vector<std::string>& args) {
  const Options options = parse_options(args,
                                        {"--rig", "--take", "--out", "--neutral-frame",
                                         "--obj-every", "--mesh", "--rig-units", "--retarget"},
                                        {"--apply-head-pose"});
  const fs::path rig_path = options.required("apply", "--rig");
  const fs::path take_path = options.required("apply", "--take");
  const fs::path out_path = options.required("apply", "--out");
  std::size_t neutral_frame = 0;
  if (options.has("--neutral-frame"))
    neutral_frame = parse_count("--neutral-frame", options.value("--neutral-frame"));
  std::size_t obj_every = 0;
  fs::path obj_dir;
  if (options.has("--obj-every")) {
    obj_every = parse_count("--obj-every", options.value("--obj-every"));
    if (obj_every == 0) throw UsageError("option --obj-every needs N of at least 1");
    obj_dir = options.value("--obj-dir");
  }
  if (options.has("--mesh") && obj_every == 0)
    throw UsageError("option --mesh gives the faces of --obj-every's OBJ files; give both");
  const Units rig_units =
      options.has("--rig-units") ? parse_units(options.value("--rig-units")) : Units::Centimetres;
  RemapperOptions remapper_options;
  remapper_options.apply_head_pose = options.has("--apply-head-pose");
  if (options.has("--retarget")) {
    const std::string& r = options.value("--retarget");
    if (r == "eq6") {
      remapper_options.retarget = Retarget::eq6;
    } else if (r != "identity") {
      throw UsageError("option --retarget takes identity or eq6, got '" + r + "'");
    }
  }
  std::string ext = take_path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext != ".c3d" && ext != ".trc") {
    throw InvalidInputError("apply: '" + take_path.string() +
                            "' is not a marker take (expected .c3d or .trc)");
  }

  Clock::time_point start = Clock::now();
  auto rig = std::make_shared<const Rig>(read_rig(rig_path));
  const Take take = ext == ".c3d" ? read_c3d(take_path) : read_trc(take_path);
  PolygonMesh faces;
  if (options.has("--mesh")) {
    faces = read_obj(options.value("--mesh"));
    if (faces.vertex_count() != rig->vertex_count) {
      throw InvalidInputError("apply: mesh '" + options.value("--mesh") + "' has " +
                              std::to_string(faces.vertex_count()) + " vertices, the rig " +
                              std::to_string(rig->vertex_count));
    }
  }
  const double load_s = seconds_since(start);

  // The rig's markers in the take, by name.
  const std::size_t K = rig->marker_count();
  std::vector<int> column(K);
  std::string missing;
  for (std::size_t k = 0; k < K; ++k) {
    column[k] = take.marker_index(rig->marker_names[k]);
    if (column[k] < 0) missing += (missing.empty() ? "" : ", ") + rig->marker_names[k];
  }
  if (!missing.empty()) {
    throw InvalidInputError("apply: take '" + take_path.string() + "' lacks the rig's markers " +
                            missing);
  }
  if (neutral_frame >= take.frame_count()) {
    throw InvalidInputError("apply: neutral frame " + std::to_string(neutral_frame) +
                            " of a take of " + std::to_string(take.frame_count()) + " frames");
  }
  if (take.frame_valid[neutral_frame] == 0) {
    throw InvalidInputError("apply: neutral frame " + std::to_string(neutral_frame) +
                            " lost tracking (no valid marker)");
  }
  const double scale = millimetres_per_unit(take.units) / millimetres_per_unit(rig_units);
  std::vector<Eigen::Vector3d> markers(K);
  std::vector<std::uint8_t> validity(K);
  const auto load_frame = [&](std::size_t f) {
    std::size_t valid = 0;
    for (std::size_t k = 0; k < K; ++k) {
      const auto m = static_cast<std::size_t>(column[k]);
      validity[k] = take.is_valid(f, m) ? 1 : 0;
      markers[k] = validity[k]
                       ? Eigen::Vector3d(scale * take.position(f, m))
                       : Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
      valid += validity[k];
    }
    return valid;
  };

  Remapper remapper(rig, remapper_options);
  load_frame(neutral_frame);
  remapper.calibrate(markers, validity);

  if (out_path.has_parent_path()) fs::create_directories(out_path.parent_path());
  if (obj_every) fs::create_directories(obj_dir);
  FrvcWriter writer(out_path, static_cast<std::uint32_t>(take.frame_count()), rig->vertex_count,
                    take.rate_hz);
  std::vector<float> out(rig->rest);  // a lost first frame holds the rest pose
  std::size_t held = 0, filled = 0, pose_holds = 0, objs = 0;
  double apply_s = 0.0;
  PolygonMesh obj = faces;
  obj.V.resize(rig->vertex_count, 3);
  for (std::size_t f = 0; f < take.frame_count(); ++f) {
    if (take.frame_valid[f] == 0 || load_frame(f) == 0) {
      ++held;
    } else {
      const Clock::time_point t = Clock::now();
      const FrameResult r = remapper.apply(markers, validity, out);
      apply_s += seconds_since(t);
      filled += static_cast<std::size_t>(r.filled);
      pose_holds += r.head_fit_ok ? 0 : 1;
    }
    writer.write_frame(out);
    if (obj_every && f % obj_every == 0) {
      for (Eigen::Index v = 0; v < obj.V.rows(); ++v) {
        for (int c = 0; c < 3; ++c) obj.V(v, c) = out[static_cast<std::size_t>(3 * v + c)];
      }
      char name[32];
      std::snprintf(name, sizeof name, "frame_%06zu.obj", f);
      write_obj(obj_dir / name, obj);
      ++objs;
    }
  }
  writer.close();

  const std::size_t applied = take.frame_count() - held;
  std::printf("apply %s to %s -> %s\n", rig_path.filename().string().c_str(),
              take_path.string().c_str(), out_path.string().c_str());
  std::printf(
      "  take         %zu frames at %g Hz, %zu of its markers used (units %g mm -> rig %g mm)\n",
      take.frame_count(), take.rate_hz, K, millimetres_per_unit(take.units),
      millimetres_per_unit(rig_units));
  std::printf("  calibrated   on frame %zu; retarget %s; head pose %s\n", neutral_frame,
              remapper_options.retarget == Retarget::eq6 ? "eq6" : "identity",
              remapper_options.apply_head_pose ? "applied to the output" : "removed (rig frame)");
  std::printf(
      "  frames       %zu applied, %zu lost (held the previous output); %zu markers filled, %zu "
      "frames held the previous head pose\n",
      applied, held, filled, pose_holds);
  std::printf("  time         load %.2f s; apply %.1f us per frame (%.0f frames/s)\n", load_s,
              applied ? 1e6 * apply_s / static_cast<double>(applied) : 0.0,
              apply_s > 0.0 ? static_cast<double>(applied) / apply_s : 0.0);
  std::printf("  output       %s (%ju bytes, %u vertices per frame)", out_path.string().c_str(),
              static_cast<std::uintmax_t>(fs::file_size(out_path)), rig->vertex_count);
  if (objs) std::printf("; %zu OBJ files in %s", objs, obj_dir.string().c_str());
  std::printf("\n");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return facerelay::cli::tool_main(
      "facerelay-rig", kUsage, argc, argv, [](const std::vector<std::string>& all) {
        if (all.empty()) throw UsageError("no command");
        const std::string& command = all[0];
        const std::vector<std::string> args(all.begin() + 1, all.end());
        if (command == "build") return run_build(args);
        if (command == "inspect") return run_inspect(args);
        if (command == "eval") return run_eval(args);
        if (command == "apply") return run_apply(args);
        throw UsageError("unknown command '" + command + "'");
      });
}
