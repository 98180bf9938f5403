#pragma once
// One frame of Live Link Face curves to the actor's virtual markers: the per-frame form
// of synth() (face_kit.h) for a live stream, precomputed once from the face kit so that a
// frame costs #markers × #driven expressions multiply-adds and no allocation.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "core/face_kit.h"
#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/mesh.h"

namespace facerelay {

/// The markers synth() would record on the actor for one frame of curves:
///
///     marker m = pose · (actor[v_m] + Σ_e w_e Δ_e[v_m]),
///
/// w_e the value of the ARKit curve driving expression e (arkit_to_ict(): BrowInnerUp and
/// CheekPuff drive both sides), pose the rotation R = Ry(yaw) · Rx(pitch) · Rz(roll) of
/// the HeadYaw, HeadPitch, HeadRoll curves (radians) about the centre of the actor's
/// bounding box (HeadMotion::Take), or the identity (HeadMotion::None). Units cm, the
/// kit's. Given the same curve values, frame() gives bit for bit what
/// synth(model, layout, actor, take, {head_motion}) gives at that frame (noise, dropouts
/// and resampling are synth's offline options and not applied here).
///
/// Holds copies of the marker vertices' rows of the actor and of the deltas (3·#M by #E
/// floats): the model need not outlive it. frame() is const and thread-safe.
class CurveMarkers {
 public:
  /// \param curve_names the names of the curves frame() is given, in that order (ARKit
  ///        names as the CSV header spells them, e.g. wire::live_link_face_curve_names())
  /// \param head_motion HeadMotion::None or HeadMotion::Take
  /// \throw InvalidInputError when the layout does not fit the model, the actor is not
  ///        #V by 3, no curve drives an expression, the model lacks an expression of
  ///        arkit_to_ict(), head_motion is Take without the three head curves, or
  ///        head_motion is Synthetic.
  CurveMarkers(const FaceModel& model, const MarkerLayout& layout, const Vertices& actor,
               const std::vector<std::string>& curve_names, HeadMotion head_motion);

  std::size_t marker_count() const { return marker_names_.size(); }
  /// The layout's marker names, the order of every frame's markers.
  const std::vector<std::string>& marker_names() const { return marker_names_; }
  std::size_t curve_count() const { return curve_count_; }
  /// The point head rotations turn about (synth's pivot), cm.
  const Eigen::Vector3d& pivot() const { return pivot_; }

  /// Writes the #M markers of one frame into `out` (#M by 3, cm; resized when its size
  /// differs, the only allocation). Returns false, and leaves `out` unspecified, when a
  /// curve that drives an expression is not finite (synth's lost frame: every marker
  /// invalid). Non-finite head angles give the identity pose, as in synth.
  /// \param curves #curve_names values
  /// \param weights scratch of #E doubles (resized when its size differs)
  /// \throw InvalidInputError when curves is not #curve_names long.
  bool frame(std::span<const double> curves, std::vector<double>& weights, Vertices& out) const;

 private:
  struct Drive {
    std::size_t curve;
    std::size_t expression;
  };

  std::vector<std::string> marker_names_;
  std::size_t curve_count_ = 0;
  std::size_t expression_count_ = 0;
  std::vector<Drive> drives_;
  Vertices actor_rows_;                    ///< #M by 3: actor[v_m]
  Eigen::MatrixXf deltas_;                 ///< 3·#M by #E: Δ_e[v_m] at rows 3m..3m+2
  int yaw_ = -1, pitch_ = -1, roll_ = -1;  ///< head curves, -1 without head motion
  Eigen::Vector3d pivot_ = Eigen::Vector3d::Zero();
};

}  // namespace facerelay
