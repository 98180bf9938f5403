// facerelay-rig eval: a rig scored against the three baselines on a face-kit take with
// exact ground truth, on exact or perturbed markers, through the runtime or not.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <numbers>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "clients/common/command_line.h"
#include "clients/rig/commands.h"
#include "clients/rig/rig_options.h"
#include "core/accuracy.h"
#include "core/errors.h"
#include "core/evaluation.h"
#include "core/face_kit.h"
#include "core/face_model.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/remapper.h"
#include "core/rig.h"
#include "core/rig_file.h"
#include "core/weight_matrix.h"

namespace facerelay::rig_tool {
namespace {

namespace fs = std::filesystem;
using cli::Options;
using cli::parse_count;
using cli::parse_number;
using cli::UsageError;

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

}  // namespace

int run_eval(const std::vector<std::string>& args) {
  const Options options =
      cli::parse_options(args,
                         {"--rig", "--kit", "--layout", "--actor", "--target", "--take", "--json",
                          "--frames", "--noise-mm", "--dropout-rate", "--seed", "--retarget",
                          "--head-translation-mm", "--head-rotation-deg", "--target-scale"},
                         {}, {"--head-motion", "--compare-clean", "--rigid-head-fit"});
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

}  // namespace facerelay::rig_tool
