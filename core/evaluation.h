#pragma once
// Offline evaluation of a linear remapping on a face-kit take with exact ground truth
// (SPEC.md, "How accuracy is measured"), and the three baselines built for an ICT target.

#include <Eigen/Core>
#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "core/accuracy.h"
#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/mesh.h"
#include "core/take.h"

namespace facerelay {

/// A linear remapping: target vertex motions = W · marker motions.
struct LinearMap {
  std::string method;  ///< the name the figures are reported under
  Eigen::MatrixXd W;   ///< #V by #K, columns in the layout's marker order
};

/// Which frames evaluate_linear_maps() scores and how.
struct EvaluationOptions {
  std::size_t first_frame = 0;  ///< first frame of the take scored
  std::size_t frame_count = 0;  ///< frames scored from first_frame; 0: to the end of the take
  AccuracyOptions accuracy;     ///< subsets, units and lip vertices (ICT defaults)
  /// The diagonal of A in the truth target + A Σ w_e Δ_e: ones for an identity of the
  /// model, the scale of a target made by scaled_identity().
  Eigen::Vector3d target_motion_scale = Eigen::Vector3d::Ones();
};

/// Scores linear maps on one take, all on the same frames in one pass.
///
/// The actor's markers are synthesised from the take (synth() with default options: no
/// head motion, no noise, no dropout), the marker motions are m = markers − actor at
/// the marker vertices (#K by 3, the actor's rest markers), and each map predicts the
/// target surface p = target + W · m; the truth g is GroundTruth's target + A Σ w_e Δ_e,
/// A = diag(options.target_motion_scale).
/// Frames where the take lost tracking (any marker invalid) are skipped. The rest pose
/// of the accumulator is `target`.
/// \param model the ICT model the layout indexes
/// \param actor #V by 3 the identity wearing the markers
/// \param target #V by 3 the identity driven
/// \param live_link a Live Link Face take (ARKit channels)
/// \param maps each W #V by #K
/// \return one Accuracy per map, in order
/// \throw InvalidInputError when a map is not #V by #K, first_frame is beyond the take,
///        and whatever synth(), GroundTruth and AccuracyAccumulator throw.
std::vector<Accuracy> evaluate_linear_maps(const FaceModel& model, const MarkerLayout& layout,
                                           const Vertices& actor, const Vertices& target,
                                           const Take& live_link, std::span<const LinearMap> maps,
                                           const EvaluationOptions& options = {});

/// The same for a single map.
Accuracy evaluate_linear_map(const FaceModel& model, const MarkerLayout& layout,
                             const Vertices& actor, const Vertices& target, const Take& live_link,
                             const Eigen::MatrixXd& W, const std::string& method,
                             const EvaluationOptions& options = {});

/// The skin surface of a mesh for the bi-Laplacian baseline: the faces whose corners
/// all lie in [0, last_vertex] (ICT face and head: 11247), triangulated.
/// \throw InvalidInputError when no face qualifies.
Triangles skin_triangles(const PolygonMesh& mesh, int last_vertex);

/// The outer boundary of a skin surface: its boundary loop of greatest perimeter on V
/// (for the ICT face and head, the neck: 54 vertices, though the mouth's loop has 74).
/// \param F #F by 3 triangles
/// \param V #V by 3 positions
/// \throw InvalidInputError when the surface is closed.
std::vector<int> outer_boundary(const Triangles& F, const Vertices& V);

/// The three baselines for a target mesh and a layout on its topology, named
/// "nearest_marker", "rbf" (on the target's marker vertices) and "biharmonic" (on
/// skin_triangles(target, last_skin_vertex), outer_boundary() on the target held still, other
/// vertices zero rows). Each W is #V by #K.
/// \throw InvalidInputError when the layout does not fit the mesh, and whatever the
///        weight functions throw.
std::vector<LinearMap> baseline_maps(const PolygonMesh& target, const MarkerLayout& layout,
                                     int last_skin_vertex = 11247);

}  // namespace facerelay
