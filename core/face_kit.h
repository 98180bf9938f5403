#pragma once
// The face kit: marker takes with exact ground truth. A Live Link Face take (ARKit
// blendshape weights) drives the linear ICT model, whose expression deltas do not depend
// on the identity; so the markers an optical system would have recorded on the actor,
// and the true surface of any target at every frame, both follow from the weights.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/mesh.h"
#include "core/take.h"

namespace facerelay {

/// Per-frame ICT expression weights: the mapped ARKit weights of a take, in a model's
/// expression order. The ground truth of every evaluation is computed from these.
struct ExpressionTrack {
  double rate_hz = 0.0;
  std::vector<std::string> expression_names;  ///< #E, the model's order
  std::vector<double> timestamps_s;           ///< #frames
  std::vector<std::uint8_t> frame_valid;      ///< #frames, 0 at lost-tracking frames
  std::vector<double> weights;                ///< #frames × #E; zero at lost frames

  std::size_t frame_count() const { return timestamps_s.size(); }
  std::size_t expression_count() const { return expression_names.size(); }
  /// The #E weights of frame f.
  std::span<const double> frame(std::size_t f) const {
    return {weights.data() + f * expression_count(), expression_count()};
  }
};

/// Maps a Live Link Face take's ARKit channels to the model's expressions with
/// arkit_to_ict(): w_e = value of the ARKit channel driving e (BrowInnerUp and CheekPuff
/// drive both sides; TongueOut and the head and eye angles drive nothing). Expressions
/// no channel drives, and drives whose channel the take lacks, get weight 0. A frame
/// with frame_valid = 0 or a non-finite driving value is a lost frame (weights zero,
/// frame_valid 0). Frames, times and rate are the take's.
/// \throw InvalidInputError when the take has none of the ARKit channels, or the model
///        lacks an expression the mapping names.
ExpressionTrack expression_track(const Take& live_link, const FaceModel& model);

/// Resamples a take's channels at `rate_hz`: output frame k is at time k / rate_hz, for
/// every such time up to the take's last timestamp, each channel linearly interpolated
/// between the two input frames around it. An output frame is lost (frame_valid 0,
/// channels NaN) when an input frame it interpolates from with non-zero weight is lost.
/// Markers are not carried over; timecodes follow the first frame's (empty when it has
/// none).
/// \pre the take's timestamps increase.
/// \throw InvalidInputError when rate_hz is not positive, the take has no frames, or its
///        timestamps do not increase.
Take resample_channels(const Take& take, double rate_hz);

/// Where the rigid head motion of a synthesised take comes from.
enum class HeadMotion {
  None,       ///< the head stays still (pose = identity)
  Take,       ///< the take's HeadYaw, HeadPitch, HeadRoll channels (radians), no translation
  Synthetic,  ///< a smooth seeded path: sums of low-frequency sines
};

/// How synth() records a take. Every random choice comes from `seed`: the same options
/// give the same take.
struct SynthOptions {
  /// Head motion; applied to the face about `SynthResult::pivot` (the centre of the
  /// actor's bounding box). Rotation R = Ry(yaw) · Rx(pitch) · Rz(roll), axes of the
  /// model (+Y up, +Z forward). ARKit's head angles are radians: the shipped takes hold
  /// zeros in HeadYaw/Pitch/Roll (the app recorded no head rotation) and eye angles
  /// within ±0.64, i.e. ±37°. CLI: --head-motion none|take|synthetic.
  HeadMotion head_motion = HeadMotion::None;
  /// Synthetic motion: bound on each axis of the pivot's displacement, mm.
  /// CLI: --head-translation-mm.
  double head_translation_mm = 10.0;
  /// Synthetic motion: bound on each of yaw, pitch and roll, degrees.
  /// CLI: --head-rotation-deg.
  double head_rotation_deg = 10.0;
  /// Gaussian noise added to every marker coordinate after the head motion: standard
  /// deviation per axis, mm (0: none). CLI: --noise-mm.
  double noise_mm = 0.0;
  /// Long-run fraction of marker samples that drop out, in [0, 1). Each marker follows
  /// its own two-state chain: bursts start at random and last a geometric number of
  /// frames of mean `dropout_burst_frames`. CLI: --dropout-rate.
  double dropout_rate = 0.0;
  /// Mean length of a dropout burst, frames (at least 1). CLI: --dropout-burst.
  double dropout_burst_frames = 5.0;
  /// Output frame rate, Hz; 0 keeps the take's own frames, times and rate; otherwise
  /// the take is resampled with resample_channels(). CLI: --rate.
  double rate_hz = 0.0;
  /// Seed of the noise, the dropouts and the synthetic path (each its own stream).
  /// CLI: --seed.
  std::uint64_t seed = 1;
};

/// A synthesised marker take and what it was made from.
struct SynthResult {
  /// The markers: named as the layout, units cm, rate the output rate; at a lost frame
  /// every marker is invalid and frame_valid is 0; dropped markers are invalid (NaN).
  Take markers;
  /// The true ICT weights of every output frame (for GroundTruth and evaluation).
  ExpressionTrack expressions;
  /// #frames head poses, cm: a valid marker before noise is pose · (actor + Σ w_e Δ_e).
  std::vector<Eigen::Isometry3d> head_poses;
  Eigen::Vector3d pivot = Eigen::Vector3d::Zero();  ///< the point rotations turn about, cm
  std::size_t lost_frames = 0;     ///< frames with every marker invalid (tracking lost)
  std::size_t dropouts = 0;        ///< marker samples dropped on frames that were not lost
  std::size_t dropout_bursts = 0;  ///< bursts that dropped at least one such sample
};

/// Synthesises the marker take an optical system would have recorded on the actor:
/// at output frame f, marker m on layout vertex v_m is at
///
///     head_poses[f] · (actor[v_m] + Σ_e w_e(f) Δ_e[v_m]) + noise,
///
/// with w(f) = expression_track() of the (resampled) take.
/// \param model the ICT model the layout's vertices index
/// \param layout markers on the model's topology
/// \param actor #V by 3 the actor's identity
/// \param live_link a Live Link Face take (ARKit channels)
/// \throw InvalidInputError when the layout does not fit the model, the actor is not
///        #V by 3, the take has no ARKit channel, HeadMotion::Take is asked of a take
///        without the head angles, or an option is out of range (negative noise or bounds,
///        dropout rate outside [0, 1), burst under 1, negative rate).
SynthResult synth(const FaceModel& model, const MarkerLayout& layout, const Vertices& actor,
                  const Take& live_link, const SynthOptions& options = {});

/// The poses of the synthetic head path of `options` at the given times: each of the
/// three translation components and yaw, pitch, roll is a sum of three sines of random
/// frequency in [0.05, 0.5] Hz and random phase whose amplitudes add up to the bound,
/// so it never leaves [−bound, bound]. The pivot turns about itself and moves by the
/// translation: pose · x = R (x − pivot) + pivot + d.
std::vector<Eigen::Isometry3d> synthetic_head_path(std::span<const double> times_s,
                                                   const Eigen::Vector3d& pivot,
                                                   const SynthOptions& options);

/// The centre of the bounding box of the actor's vertices: the point synth()'s head
/// motion turns about (SynthResult::pivot).
/// \pre actor is not empty.
Eigen::Vector3d head_pivot(const Vertices& actor);

/// The head pose HeadMotion::Take gives for the angles of a frame (radians): the rotation
/// R = Ry(yaw) · Rx(pitch) · Rz(roll) about `pivot`, pose · x = R (x − pivot) + pivot.
Eigen::Isometry3d head_pose(double yaw, double pitch, double roll, const Eigen::Vector3d& pivot);

/// A target identity made from `identity` by the known anisotropic scale
/// A = diag(scale) about the centre c of its bounding box (all vertices):
///
///     V' = c + A (V − c).
///
/// Its expressions are the scaled ones, so its true surface at weights w is
/// V' + A Σ_e w_e Δ_e (GroundTruth with motion_scale = scale): a target whose proportions
/// differ from the actor's by a known amount, where eq. (6)'s retargeting has a known
/// answer. The centre only translates the result; every figure of the evaluation is
/// invariant to it.
/// \param identity #V by 3
/// \param scale the three factors of A, each positive and finite
/// 	hrow InvalidInputError when a factor is not positive and finite or identity is empty.
Vertices scaled_identity(const Vertices& identity, const Eigen::Vector3d& scale);

/// The true surface of a target identity at every frame of a track, computed on demand
/// frame by frame into the caller's buffer (a take's dense surfaces are never held):
///
///     S_f = target + A Σ_e w_e(f) Δ_e,
///
/// A = diag(motion_scale), the identity by default (a target made by scaled_identity
/// takes its scale).
///
/// The surface is in the model's frame, without head motion (apply SynthResult's
/// head_poses to compare with a moving result). Keeps a reference to the model, which
/// must outlive it.
class GroundTruth {
 public:
  /// \pre track's expressions are the model's (as expression_track() gives).
  /// \param motion_scale the diagonal of A (see the class comment)
  /// \throw InvalidInputError when target is not #V by 3, the track's expression
  ///        names differ from the model's, or a factor of motion_scale is not finite.
  GroundTruth(const FaceModel& model, Vertices target, ExpressionTrack track,
              const Eigen::Vector3d& motion_scale = Eigen::Vector3d::Ones());

  std::size_t frame_count() const { return track_.frame_count(); }
  const ExpressionTrack& expressions() const { return track_; }
  const Vertices& target() const { return target_; }
  const Eigen::Vector3d& motion_scale() const { return motion_scale_; }
  /// Whether frame f has a truth (tracking was not lost).
  bool is_valid(std::size_t f) const { return track_.frame_valid[f] != 0; }

  /// Writes S_f into out (#V by 3, resized when its size differs). Returns false at a
  /// lost frame, where out holds the target at rest (all weights zero).
  /// \throw InvalidInputError when f is out of range.
  bool frame(std::size_t f, Vertices& out) const;
  /// S_f at selected vertices: row i of out is vertex `vertex_indices[i]`.
  /// Returns false at a lost frame.
  bool frame_at(std::size_t f, std::span<const int> vertex_indices, Vertices& out) const;

 private:
  std::span<const double> weights(std::size_t f, const char* function) const;
  /// out.row(i) ← target.row(v_i) + A (out.row(i) − target.row(v_i)), v_i = vertex(i).
  template <typename VertexOf>
  void scale_motion(Vertices& out, VertexOf vertex) const;

  const FaceModel* model_;
  Vertices target_;
  ExpressionTrack track_;
  Eigen::Vector3d motion_scale_ = Eigen::Vector3d::Ones();
};

}  // namespace facerelay
