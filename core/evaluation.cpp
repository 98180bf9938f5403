#include "core/evaluation.h"

#include <algorithm>
#include <string>

#include "core/baseline_weights.h"
#include "core/errors.h"
#include "core/face_kit.h"
#include "core/mesh_topology.h"

namespace facerelay {

std::vector<Accuracy> evaluate_linear_maps(const FaceModel& model, const MarkerLayout& layout,
                                           const Vertices& actor, const Vertices& target,
                                           const Take& live_link, std::span<const LinearMap> maps,
                                           const EvaluationOptions& options) {
  const auto V = static_cast<Eigen::Index>(model.vertex_count());
  const auto K = static_cast<Eigen::Index>(layout.markers.size());
  for (const LinearMap& map : maps) {
    if (map.W.rows() != V || map.W.cols() != K) {
      throw InvalidInputError("evaluate_linear_maps: map \"" + map.method + "\" is " +
                              std::to_string(map.W.rows()) + " by " + std::to_string(map.W.cols()) +
                              ", expected " + std::to_string(V) + " by " + std::to_string(K));
    }
  }
  const SynthResult synthesised = synth(model, layout, actor, live_link);
  const Take& markers = synthesised.markers;
  const GroundTruth truth(model, target, synthesised.expressions, options.target_motion_scale);
  const std::size_t frames = markers.frame_count();
  if (options.first_frame >= frames) {
    throw InvalidInputError("evaluate_linear_maps: first frame " +
                            std::to_string(options.first_frame) + " of a take of " +
                            std::to_string(frames) + " frames");
  }
  const std::size_t end = options.frame_count == 0
                              ? frames
                              : std::min(frames, options.first_frame + options.frame_count);

  Eigen::Matrix<double, Eigen::Dynamic, 3> rest_markers(K, 3);
  for (Eigen::Index k = 0; k < K; ++k)
    rest_markers.row(k) = actor.row(layout.markers[static_cast<std::size_t>(k)].vertex);

  std::vector<AccuracyAccumulator> accumulators;
  accumulators.reserve(maps.size());
  for (std::size_t i = 0; i < maps.size(); ++i) accumulators.emplace_back(target, options.accuracy);

  Eigen::Matrix<double, Eigen::Dynamic, 3> motion(K, 3);
  Vertices true_surface;
  Vertices predicted(V, 3);
  for (std::size_t f = options.first_frame; f < end; ++f) {
    bool is_complete = true;
    for (Eigen::Index k = 0; k < K && is_complete; ++k)
      is_complete = markers.is_valid(f, static_cast<std::size_t>(k));
    if (!is_complete || !truth.frame(f, true_surface)) continue;
    for (Eigen::Index k = 0; k < K; ++k)
      motion.row(k) =
          markers.position(f, static_cast<std::size_t>(k)).transpose() - rest_markers.row(k);
    for (std::size_t i = 0; i < maps.size(); ++i) {
      predicted.noalias() = maps[i].W * motion;
      predicted += target;
      accumulators[i].add_frame(predicted, true_surface);
    }
  }

  std::vector<Accuracy> results;
  results.reserve(maps.size());
  for (std::size_t i = 0; i < maps.size(); ++i)
    results.push_back(accumulators[i].result(maps[i].method));
  return results;
}

Accuracy evaluate_linear_map(const FaceModel& model, const MarkerLayout& layout,
                             const Vertices& actor, const Vertices& target, const Take& live_link,
                             const Eigen::MatrixXd& W, const std::string& method,
                             const EvaluationOptions& options) {
  const std::vector<LinearMap> maps{{method, W}};
  return evaluate_linear_maps(model, layout, actor, target, live_link, maps, options).front();
}

Triangles skin_triangles(const PolygonMesh& mesh, int last_vertex) {
  std::vector<int> faces;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    const auto corners = mesh.face(f);
    if (std::all_of(corners.begin(), corners.end(),
                    [&](int v) { return v >= 0 && v <= last_vertex; }))
      faces.push_back(static_cast<int>(f));
  }
  if (faces.empty()) {
    throw InvalidInputError("skin_triangles: no face has all its corners in [0, " +
                            std::to_string(last_vertex) + "]");
  }
  // Keep the whole vertex numbering: only the faces are selected.
  PolygonMesh skin;
  skin.V = mesh.V;
  for (const int f : faces) skin.add_face(mesh.face(static_cast<std::size_t>(f)));
  return triangulate(skin).F;
}

std::vector<int> outer_boundary(const Triangles& F, const Vertices& V) {
  const std::vector<std::vector<int>> loops = boundary_loops(F);
  if (loops.empty()) throw InvalidInputError("outer_boundary: the surface is closed");
  const auto perimeter = [&](const std::vector<int>& loop) {
    double length = 0.0;
    for (std::size_t i = 0; i < loop.size(); ++i)
      length += (V.row(loop[i]) - V.row(loop[(i + 1) % loop.size()])).norm();
    return length;
  };
  return *std::max_element(loops.begin(), loops.end(), [&](const auto& a, const auto& b) {
    return perimeter(a) < perimeter(b);
  });
}

std::vector<LinearMap> baseline_maps(const PolygonMesh& target, const MarkerLayout& layout,
                                     int last_skin_vertex) {
  layout.check(target.vertex_count());
  std::vector<int> marker_vertices;
  marker_vertices.reserve(layout.markers.size());
  for (const auto& marker : layout.markers) marker_vertices.push_back(marker.vertex);

  std::vector<LinearMap> maps;
  maps.push_back(
      {"nearest_marker", Eigen::MatrixXd(nearest_marker_weights(target.V, marker_vertices))});
  maps.push_back({"rbf", rbf_weights(target.V, marker_vertices)});
  const Triangles F = skin_triangles(target, last_skin_vertex);
  maps.push_back({"biharmonic",
                  biharmonic_weights(F, target.V, marker_vertices, outer_boundary(F, target.V))});
  return maps;
}

}  // namespace facerelay
