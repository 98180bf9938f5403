#pragma once
// Head stabilization: the rigid fit of the head-stable markers to their neutral
// positions, so that face motion is remapped in the head's frame and the head pose is
// passed on separately (SPEC.md, "The actor's head moves").

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

namespace facerelay {

/// A proper rigid motion `p ↦ R p + t` (R orthonormal, det R = +1).
struct RigidTransform {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  /// `R p + t`.
  Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return R * p + t; }
  /// The inverse motion, `Rᵀ (p − t)`.
  Eigen::Vector3d apply_inverse(const Eigen::Vector3d& p) const { return R.transpose() * (p - t); }
};

/// Options of rigid_fit and HeadStabilizer.
struct RigidFitOptions {
  /// The fit is refused (empty result) when the second singular value of the weighted
  /// cross-covariance is below this fraction of the first: the valid points are
  /// (nearly) collinear or coincident and the rotation about their line is undetermined.
  double min_singular_ratio = 1e-6;
};

/// Least-squares rigid fit without scale (Kabsch; Umeyama 1991 with s = 1):
/// the proper rotation R and translation t minimising `Σ_i w_i |R s_i + t − d_i|²`.
/// R comes from the SVD of the weighted cross-covariance `H = Σ w_i (s_i − s̄)(d_i − d̄)ᵀ
/// = U Σ Vᵀ` as `R = V diag(1, 1, sign det(V Uᵀ)) Uᵀ`, so a reflection in the data gives
/// the best proper rotation (det R = +1), never a mirror; `t = d̄ − R s̄`.
///
/// A point takes part when its weight is positive and both of its positions are finite
/// (NaN or infinite coordinates are treated as missing, not as errors).
///
/// \param source  #N source points s_i (e.g. the neutral rigid markers)
/// \param target  #N target points d_i (the same markers in the current frame)
/// \param weights #N non-negative weights (0 = invalid), or empty for all 1
/// \returns the transform mapping source onto target; empty when fewer than three
///          points take part or they are degenerate (collinear, coincident; see
///          RigidFitOptions::min_singular_ratio). Exact for noiseless data.
/// \throw InvalidInputError when the sizes differ or a weight is negative or not finite.
/// Does not allocate.
std::optional<RigidTransform> rigid_fit(std::span<const Eigen::Vector3d> source,
                                        std::span<const Eigen::Vector3d> target,
                                        std::span<const double> weights = {},
                                        const RigidFitOptions& options = {});

/// Stabilizes frames on the head-rigid markers: built once from the neutral frame and
/// the indices of the rigid markers, then `stabilize` fits each frame's pose (the rigid
/// motion neutral → current) and `to_head_frame` maps the frame's markers into the head
/// frame, `x_head = Rᵀ (x − t)`, where only face motion is left.
///
/// When a frame cannot be fitted (fewer than three valid non-collinear rigid markers)
/// the last fitted pose is held (identity before the first fit), so the face never
/// snaps; such frames are counted. No allocation after construction.
class HeadStabilizer {
 public:
  /// \param neutral_markers #M neutral positions of all markers of the layout
  /// \param rigid_markers   indices into `neutral_markers` of the head-rigid markers
  /// \throw InvalidInputError when an index is out of range or repeated, a neutral
  ///        rigid marker is not finite, or the neutral rigid markers are themselves
  ///        degenerate (fewer than three, or collinear).
  HeadStabilizer(std::span<const Eigen::Vector3d> neutral_markers,
                 std::span<const int> rigid_markers, const RigidFitOptions& options = {});

  /// Fits the pose of one frame.
  /// \param markers  #M positions of all markers in the current frame
  /// \param validity #M flags, non-zero where the marker is valid; empty for all valid.
  ///                 Non-finite positions count as invalid whatever their flag.
  /// \returns the pose neutral → current, or the last fitted pose when this frame
  ///          cannot be fitted (see last_fit_succeeded()).
  /// \throw InvalidInputError when the sizes are not #M.
  const RigidTransform& stabilize(std::span<const Eigen::Vector3d> markers,
                                  std::span<const std::uint8_t> validity = {});

  /// Maps `markers` into the head frame of the current pose, `x_head = Rᵀ (x − t)`,
  /// writing `out` (may alias `markers`). Non-finite positions stay non-finite.
  /// \throw InvalidInputError when the sizes differ.
  void to_head_frame(std::span<const Eigen::Vector3d> markers,
                     std::span<Eigen::Vector3d> out) const;

  const RigidTransform& pose() const { return pose_; }
  /// Whether the last call of stabilize fitted its frame (false before any call).
  bool last_fit_succeeded() const { return last_fit_succeeded_; }
  /// How many frames could not be fitted and held the previous pose.
  std::size_t failed_fit_count() const { return failed_fit_count_; }
  std::size_t marker_count() const { return marker_count_; }
  const std::vector<int>& rigid_markers() const { return rigid_markers_; }

 private:
  std::size_t marker_count_ = 0;
  std::vector<int> rigid_markers_;
  std::vector<Eigen::Vector3d> neutral_rigid_;  ///< neutral positions of rigid_markers_
  std::vector<Eigen::Vector3d> frame_rigid_;    ///< scratch: the frame's rigid markers
  std::vector<double> weights_;                 ///< scratch: 1 valid, 0 invalid
  RigidFitOptions options_;
  RigidTransform pose_;
  bool last_fit_succeeded_ = false;
  std::size_t failed_fit_count_ = 0;
};

}  // namespace facerelay
