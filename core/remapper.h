#pragma once
// The per-frame runtime: a compiled Rig plus one actor's calibration turns each frame of
// labelled markers into the rig's vertex buffer (SPEC.md steps 4 and after, with the
// head stabilised and gaps filled). Building the rig is the one-off (build_weights,
// make_rig, read_rig); a Remapper is the stateful object that applies frames, after
// geometry-central's heatMethodDistance / HeatMethodDistanceSolver.

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/gap_fill.h"
#include "core/head_stabilization.h"
#include "core/local_frame_retarget.h"
#include "core/rig.h"
#include "core/rig_kernel.h"
#include "core/weight_matrix.h"

namespace facerelay {

/// How the actor's key-point motions become the target's (eq. (6) or none).
enum class Retarget : std::uint8_t {
  identity,       ///< m1 = m: the target moves by the actor's motion as captured
  eq6,            ///< m1 = R_k m, eq. (6)'s local bounding boxes (local_frame_retarget)
  global_affine,  ///< m1 = A m, one box for the whole face (global_affine_retarget)
};

/// The names the tools use: "identity", "eq6", "global".
const char* retarget_name(Retarget retarget);
/// The Retarget of a name of retarget_name(), empty for anything else.
std::optional<Retarget> parse_retarget(const std::string& name);

/// Options of Remapper.
struct RemapperOptions {
  /// Default identity. On the ICT data an expression's delta is the same on every
  /// identity, so R = I is the exact answer there and any retargeting can only add error;
  /// for an actor and a target of different proportions global_affine scales the motion
  /// to the target's face as a whole, and eq6 (the paper's) to its local key mesh, which
  /// measured worse on the lips (global_affine_retarget).
  Retarget retarget = Retarget::identity;
  /// Default false: the output is in the rig's own frame with the head motion removed
  /// (the pose is returned in FrameResult for the renderer). True: the output is moved
  /// by the head pose, `v ↦ R v + t`, with the pose (neutral → current, capture
  /// coordinates) applied in the rig's coordinates as is.
  bool apply_head_pose = false;
  /// Default true: when the rig has an example correction (and so a marker model Π,
  /// example_correction.h), the head pose is refined on every valid marker, not only the
  /// rigid ones, jointly with the expressions: the head-frame marker motion is modelled
  /// as a small rigid motion plus the examples' motion, and the rigid part is removed
  /// (Gauss–Newton, `head_fit_passes` times); missing markers take the model's
  /// prediction. Markers that expressions move (a brow raise moves the forehead markers
  /// ict39 lists as rigid) then no longer pass for head motion.
  bool expression_aware_head_fit = true;
  int head_fit_passes = 3;                 ///< Gauss–Newton passes of the expression-aware fit
  GapFillOptions gap_fill;                 ///< the GapFiller's rings (key-mesh neighbours)
  RigidFitOptions rigid_fit;               ///< the HeadStabilizer's fit
  LocalFrameRetargetOptions local_frames;  ///< eq. (6)'s frames (Retarget::eq6)
};

/// What apply reports about one frame.
struct FrameResult {
  RigidTransform head_pose;  ///< the head's rigid motion neutral → current
  int filled = 0;            ///< markers filled by the GapFiller (invalid or not finite)
  bool head_fit_ok = false;  ///< false when the pose of the previous frame was held
};

/// Applies frames of one actor to one rig:
///
///   1. stabilise: fit the pose P = (R, t) of the rigid markers neutral → current
///      (HeadStabilizer), and map the markers to the head frame, x ← Rᵀ (x − t);
///   2. fill the markers that are flagged invalid or not finite (GapFiller, key-mesh
///      rings), so a NaN never reaches the output; with the rig's marker model
///      (RemapperOptions::expression_aware_head_fit), refine the pose jointly with the
///      examples' expression motion on every valid marker, and fill the missing markers
///      from the model;
///   3. key-point motions m_k = x_k − n_k (n the actor's neutral), retargeted
///      m1_k = R_k m_k (Retarget::eq6) or m1_k = m_k; a motion shorter than 1e-9 of the
///      key mesh's size is the rounding of the rigid fit and is taken as zero, so the
///      neutral frame gives the rest pose bit for bit;
///   4. out = rest + W · m1 (float; CompiledWeights, compiled from the rig's W and rest
///      when the Remapper is made, equal to apply_weights within float rounding), then
///      out += U · (Q · m1), the rig's example correction (nothing when it has none);
///   5. with RemapperOptions::apply_head_pose, out ← R out + t.
///
/// calibrate() allocates; apply() does not allocate, is deterministic (same frames in,
/// same bytes out) and never writes a non-finite value for finite rig data. One
/// Remapper is not for concurrent use; make one per thread (they can share the Rig).
class Remapper {
 public:
  /// \throw InvalidInputError when rig is null or fails Rig::check, or the rig has fewer
  ///        than three rigid markers.
  explicit Remapper(std::shared_ptr<const Rig> rig, const RemapperOptions& options = {});
  /// The same on a compiled rig shared with other Remappers (each keeps its own
  /// calibration and scratch; the rig's data and compiled weights are read-only).
  /// \throw InvalidInputError as above, or when `compiled` is null.
  explicit Remapper(std::shared_ptr<const CompiledRig> compiled,
                    const RemapperOptions& options = {});

  /// Calibrates for an actor from a neutral frame: the actor's neutral n, the
  /// HeadStabilizer on the rig's rigid markers, the GapFiller on the key mesh, and
  /// (Retarget::eq6) the R_k of eq. (6) between the actor's neutral key mesh and the
  /// rig's rest key points. May be called again at any time (a new actor); the head
  /// pose starts again at the identity.
  ///
  /// Neutral markers flagged invalid or not finite are estimated from the rig: the rig's
  /// rest key points are rigidly fitted (rigid_fit) to the valid neutral markers and the
  /// missing ones take their fitted rest positions.
  /// \param neutral  #K marker positions, layout order, in the capture's units (the rig's)
  /// \param validity #K flags, non-zero where valid; empty for all valid
  /// \throw InvalidInputError when the sizes are not #K, the valid neutral markers are too
  ///        few or degenerate to place the missing ones, or what HeadStabilizer, GapFiller
  ///        or local_frame_retarget throw.
  void calibrate(std::span<const Eigen::Vector3d> neutral,
                 std::span<const std::uint8_t> validity = {});

  /// Applies one frame (see the class comment).
  /// \param markers  #K positions, layout order; NaN or infinite ones count as missing
  /// \param validity #K flags, non-zero where valid; empty for all valid
  /// \param out      3·#V floats, x y z per vertex in the input mesh's order
  /// \throw std::logic_error when calibrate has not been called.
  /// \throw InvalidInputError when a size is wrong.
  FrameResult apply(std::span<const Eigen::Vector3d> markers,
                    std::span<const std::uint8_t> validity, std::span<float> out);
  /// The same with the markers as 3·#K floats, x y z per marker (the wire's form).
  FrameResult apply(std::span<const float> markers, std::span<const std::uint8_t> validity,
                    std::span<float> out);

  bool is_calibrated() const { return stabilizer_.has_value(); }
  const Rig& rig() const { return *rig_; }
  const RemapperOptions& options() const { return options_; }
  /// The actor's neutral (#K, missing ones estimated); empty before calibrate.
  const std::vector<Eigen::Vector3d>& actor_neutral() const { return neutral_; }
  /// The #K matrices applied to the motions (identity for Retarget::identity); empty
  /// before calibrate.
  const std::vector<Eigen::Matrix3d>& retarget_matrices() const { return R_; }
  /// The retargeted motions m1 the last apply() gave the RigKernel (3·#K floats, x y z
  /// per key point, in the rig's unit; empty before calibrate): with the head
  /// pose, everything the frame's vertices are made of.
  std::span<const float> last_motions() const { return motion_; }

 private:
  struct RigChecked {};  ///< the rig passed check_rig
  Remapper(std::shared_ptr<const CompiledRig> compiled, const RemapperOptions& options, RigChecked);
  FrameResult apply_frame(std::span<const std::uint8_t> validity, std::span<float> out,
                          const char* function);

  std::shared_ptr<const Rig> rig_;
  RemapperOptions options_;
  std::vector<Eigen::Vector3d> neutral_;  ///< #K actor neutral
  std::vector<Eigen::Matrix3d> R_;        ///< #K
  std::optional<HeadStabilizer> stabilizer_;
  std::optional<GapFiller> filler_;
  double motion_floor_squared_ = 0.0;  ///< (1e-9 · key mesh size)²
  // Per-frame scratch, sized by calibrate.
  std::vector<Eigen::Vector3d> frame_;  ///< #K markers, then in the head frame
  std::vector<std::uint8_t> valid_;     ///< #K
  std::vector<float> motion_;           ///< 3·#K retargeted motions
  // The expression-aware head fit (empty when the rig has no marker model or it is off).
  Eigen::MatrixXd actor_model_;            ///< Π in the actor's space (calibrate)
  std::vector<Eigen::Vector3d> captured_;  ///< #K markers as captured
  using Vector6d = Eigen::Matrix<double, 6, 1>;
  Eigen::Matrix<double, 6, Eigen::Dynamic> pose_update_;  ///< G, 6 × 3·#K (calibrate)
  Eigen::Vector3d centroid_ = Eigen::Vector3d::Zero();    ///< the actor neutral's centroid
  Eigen::VectorXd fit_motion_;                            ///< 3·#K
  Eigen::VectorXd explained_;                             ///< 3·#K, Π m
  RigKernel kernel_;  ///< the rig's W, rest and correction, compiled in the constructor
};

}  // namespace facerelay
