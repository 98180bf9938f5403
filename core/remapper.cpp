#include "core/remapper.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include "core/errors.h"
#include "core/weight_matrix.h"

namespace facerelay {
namespace {

bool is_finite(const Eigen::Vector3d& p) { return p.allFinite(); }

std::vector<Eigen::Vector3d> rows(const Vertices& V) {
  std::vector<Eigen::Vector3d> out(static_cast<std::size_t>(V.rows()));
  for (Eigen::Index i = 0; i < V.rows(); ++i)
    out[static_cast<std::size_t>(i)] = V.row(i).transpose();
  return out;
}

/// RMS distance of the points from their centroid.
double rms_radius(const Vertices& V) {
  if (V.rows() == 0) return 0.0;
  const Eigen::RowVector3d centroid = V.colwise().mean();
  return std::sqrt((V.rowwise() - centroid).squaredNorm() / static_cast<double>(V.rows()));
}

}  // namespace

const char* retarget_name(Retarget retarget) {
  switch (retarget) {
    case Retarget::eq6:
      return "eq6";
    case Retarget::global_affine:
      return "global";
    case Retarget::identity:
      break;
  }
  return "identity";
}

std::optional<Retarget> parse_retarget(const std::string& name) {
  for (const Retarget r : {Retarget::identity, Retarget::eq6, Retarget::global_affine}) {
    if (name == retarget_name(r)) return r;
  }
  return std::nullopt;
}

namespace {

/// What a Remapper needs of its rig, checked before anything is compiled.
void check_rig(const std::shared_ptr<const Rig>& rig) {
  if (!rig) throw InvalidInputError("Remapper: the rig is null");
  rig->check("Remapper: rig '" + rig->name + "'");
  if (rig->rigid_markers.size() < 3) {
    throw InvalidInputError("Remapper: rig '" + rig->name + "' has " +
                            std::to_string(rig->rigid_markers.size()) +
                            " rigid markers, at least 3 are needed for the head pose");
  }
}

std::shared_ptr<const CompiledRig> checked_and_compiled(std::shared_ptr<const Rig> rig) {
  check_rig(rig);
  return std::make_shared<const CompiledRig>(std::move(rig));
}

std::shared_ptr<const CompiledRig> checked(std::shared_ptr<const CompiledRig> compiled) {
  if (!compiled) throw InvalidInputError("Remapper: the compiled rig is null");
  check_rig(compiled->shared_rig());
  return compiled;
}

}  // namespace

Remapper::Remapper(std::shared_ptr<const Rig> rig, const RemapperOptions& options)
    : Remapper(checked_and_compiled(std::move(rig)), options, RigChecked{}) {}

Remapper::Remapper(std::shared_ptr<const CompiledRig> compiled, const RemapperOptions& options)
    : Remapper(checked(std::move(compiled)), options, RigChecked{}) {}

Remapper::Remapper(std::shared_ptr<const CompiledRig> compiled, const RemapperOptions& options,
                   RigChecked)
    : rig_(compiled->shared_rig()), options_(options) {
  if (options_.head_fit_passes < 0) {
    throw InvalidInputError("Remapper: head_fit_passes " +
                            std::to_string(options_.head_fit_passes) + " (want 0 or more)");
  }
  kernel_ = RigKernel(std::move(compiled));
}

void Remapper::calibrate(std::span<const Eigen::Vector3d> neutral,
                         std::span<const std::uint8_t> validity) {
  const Rig& rig = *rig_;
  const std::size_t K = rig.marker_count();
  if (neutral.size() != K || (!validity.empty() && validity.size() != K)) {
    throw InvalidInputError("Remapper::calibrate: " + std::to_string(neutral.size()) +
                            " neutral markers and " + std::to_string(validity.size()) +
                            " validity flags for rig '" + rig.name + "' of " + std::to_string(K) +
                            " markers");
  }
  std::vector<Eigen::Vector3d> n(neutral.begin(), neutral.end());
  std::vector<double> weights(K, 1.0);
  bool has_missing = false;
  for (std::size_t k = 0; k < K; ++k) {
    if ((!validity.empty() && validity[k] == 0) || !is_finite(n[k])) {
      weights[k] = 0.0;
      has_missing = true;
    }
  }
  if (has_missing) {
    const std::vector<Eigen::Vector3d> rest = rows(rig.key_rest);
    const std::optional<RigidTransform> fit = rigid_fit(rest, n, weights, options_.rigid_fit);
    if (!fit) {
      throw InvalidInputError("Remapper::calibrate: too few or degenerate valid neutral markers " +
                              std::string("to place the missing ones of rig '") + rig.name + "'");
    }
    for (std::size_t k = 0; k < K; ++k) {
      if (weights[k] == 0.0) n[k] = fit->apply(rest[k]);
    }
  }

  // Everything is built aside and committed at the end, so a throw leaves the previous
  // calibration in place.
  HeadStabilizer stabilizer(n, rig.rigid_markers, options_.rigid_fit);
  GapFiller filler(n, rig.key_triangles, options_.gap_fill);
  std::vector<Eigen::Matrix3d> R(K, Eigen::Matrix3d::Identity());
  if (options_.retarget != Retarget::identity) {
    Vertices actor_key(static_cast<Eigen::Index>(K), 3);
    for (std::size_t k = 0; k < K; ++k)
      actor_key.row(static_cast<Eigen::Index>(k)) = n[k].transpose();
    if (options_.retarget == Retarget::eq6) {
      R = local_frame_retarget(actor_key, rig.key_rest, rig.key_triangles, options_.local_frames);
    } else {
      R.assign(K, global_affine_retarget(actor_key, rig.key_rest));
    }
  }
  const double floor = 1e-9 * rms_radius(rig.key_rest);

  // The expression-aware head fit's pose update G (see apply_frame), about the neutral's
  // centroid; left empty (no refinement) when the examples can mimic a rigid motion.
  Eigen::Matrix<double, 6, Eigen::Dynamic> G;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  Eigen::MatrixXd actor_model;
  const std::vector<float>& model = rig.correction.marker_model;
  if (options_.expression_aware_head_fit && !model.empty() && options_.head_fit_passes > 0) {
    // The model in the actor's space: Π is the target's (its examples at its markers);
    // with eq. (6) the actor's motion is R⁻¹ of the target's, so Π_actor = R⁻¹ Π R with
    // R = diag(R_1 … R_K).
    const auto coordinates = static_cast<Eigen::Index>(3 * K);
    actor_model =
        Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            model.data(), coordinates, coordinates)
            .cast<double>();
    if (options_.retarget != Retarget::identity) {
      for (std::size_t k = 0; k < K; ++k) {
        const auto i = static_cast<Eigen::Index>(3 * k);
        actor_model.middleRows(i, 3) = R[k].inverse() * actor_model.middleRows(i, 3);
      }
      for (std::size_t k = 0; k < K; ++k) {
        const auto i = static_cast<Eigen::Index>(3 * k);
        actor_model.middleCols(i, 3) = actor_model.middleCols(i, 3) * R[k];
      }
    }
    for (const Eigen::Vector3d& p : n) centroid += p;
    centroid /= static_cast<double>(K);
    const auto rows = static_cast<Eigen::Index>(3 * K);
    Eigen::Matrix<double, Eigen::Dynamic, 6> B(rows, 6);
    for (std::size_t k = 0; k < K; ++k) {
      const Eigen::Vector3d a = n[k] - centroid;
      Eigen::Matrix3d cross;
      cross << 0.0, -a.z(), a.y(), a.z(), 0.0, -a.x(), -a.y(), a.x(), 0.0;
      B.block<3, 3>(static_cast<Eigen::Index>(3 * k), 0) = -cross;
      B.block<3, 3>(static_cast<Eigen::Index>(3 * k), 3) = Eigen::Matrix3d::Identity();
    }
    const Eigen::MatrixXd residual = Eigen::MatrixXd::Identity(rows, rows) - actor_model;  // I − Π
    const Eigen::Matrix<double, 6, Eigen::Dynamic> BtZ = B.transpose() * residual;
    const Eigen::Matrix<double, 6, 6> normal = BtZ * B;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eigen(
        0.5 * (normal + normal.transpose()));
    if (eigen.eigenvalues()[0] > 1e-6 * eigen.eigenvalues()[5]) {
      G = normal.ldlt().solve(BtZ);
    }
  }

  neutral_ = std::move(n);
  pose_update_ = std::move(G);
  actor_model_ = std::move(actor_model);
  centroid_ = centroid;
  R_ = std::move(R);
  stabilizer_.emplace(std::move(stabilizer));
  filler_.emplace(std::move(filler));
  motion_floor_squared_ = floor * floor;
  frame_.assign(K, Eigen::Vector3d::Zero());
  valid_.assign(K, 0);
  motion_.assign(3 * K, 0.0f);
  captured_.assign(K, Eigen::Vector3d::Zero());
  fit_motion_.setZero(static_cast<Eigen::Index>(3 * K));
  explained_.setZero(static_cast<Eigen::Index>(3 * K));
}

FrameResult Remapper::apply(std::span<const Eigen::Vector3d> markers,
                            std::span<const std::uint8_t> validity, std::span<float> out) {
  if (!is_calibrated()) {
    throw std::logic_error("Remapper::apply: rig '" + rig_->name + "' has not been calibrated");
  }
  if (markers.size() != frame_.size()) {
    throw InvalidInputError("Remapper::apply: " + std::to_string(markers.size()) +
                            " markers for rig '" + rig_->name + "' of " +
                            std::to_string(frame_.size()));
  }
  for (std::size_t k = 0; k < frame_.size(); ++k) frame_[k] = markers[k];
  return apply_frame(validity, out, "Remapper::apply");
}

FrameResult Remapper::apply(std::span<const float> markers, std::span<const std::uint8_t> validity,
                            std::span<float> out) {
  if (!is_calibrated()) {
    throw std::logic_error("Remapper::apply: rig '" + rig_->name + "' has not been calibrated");
  }
  if (markers.size() != 3 * frame_.size()) {
    throw InvalidInputError("Remapper::apply: " + std::to_string(markers.size()) +
                            " marker coordinates for rig '" + rig_->name + "' of " +
                            std::to_string(frame_.size()) + " markers (want 3 per marker)");
  }
  for (std::size_t k = 0; k < frame_.size(); ++k) {
    frame_[k] = Eigen::Vector3d(markers[3 * k], markers[3 * k + 1], markers[3 * k + 2]);
  }
  return apply_frame(validity, out, "Remapper::apply");
}

FrameResult Remapper::apply_frame(std::span<const std::uint8_t> validity, std::span<float> out,
                                  const char* function) {
  const Rig& rig = *rig_;
  const std::size_t K = frame_.size();
  if (!validity.empty() && validity.size() != K) {
    throw InvalidInputError(std::string(function) + ": " + std::to_string(validity.size()) +
                            " validity flags for rig '" + rig.name + "' of " + std::to_string(K) +
                            " markers");
  }
  if (out.size() != rig.rest.size()) {
    throw InvalidInputError(std::string(function) + ": an output of " + std::to_string(out.size()) +
                            " floats for rig '" + rig.name + "' of " +
                            std::to_string(rig.vertex_count) + " vertices (want 3 per vertex)");
  }
  for (std::size_t k = 0; k < K; ++k) {
    valid_[k] = (validity.empty() || validity[k] != 0) && is_finite(frame_[k]) ? 1 : 0;
  }

  FrameResult result;
  result.head_pose = stabilizer_->stabilize(frame_, valid_);
  result.head_fit_ok = stabilizer_->last_fit_succeeded();
  const bool refine = pose_update_.size() > 0 && result.head_fit_ok;
  if (refine) captured_.assign(frame_.begin(), frame_.end());
  stabilizer_->to_head_frame(frame_, frame_);
  result.filled = static_cast<int>(filler_->fill(frame_, valid_));
  if (refine) {
    // Joint head pose and expression fit (Gauss–Newton on the small rigid increment of
    // the head frame): the head-frame motion d = y − n is modelled as
    //   d ≈ B p + M w,  B_k = [−[n_k − c]× | I], p = (ω, τ),
    // with the expressions' part M w of ridge P and projector Π = M P; eliminating w
    // gives p = G d, G = (Bᵀ(I − Π)B)⁻¹ Bᵀ(I − Π) (made by calibrate). Each pass moves
    // the head frame by p and, for the markers that are missing, takes the model's
    // prediction n + Π d in place of the neighbour fill.
    Eigen::Matrix3d R = result.head_pose.R;
    Eigen::Vector3d t = result.head_pose.t;
    for (int pass = 0; pass < options_.head_fit_passes; ++pass) {
      for (std::size_t k = 0; k < K; ++k) {
        fit_motion_.segment<3>(static_cast<Eigen::Index>(3 * k)) = frame_[k] - neutral_[k];
      }
      const Vector6d p = pose_update_ * fit_motion_;
      const Eigen::Vector3d omega = p.head<3>();
      const double angle = omega.norm();
      const Eigen::Matrix3d dR = angle > 0.0
                                     ? Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix()
                                     : Eigen::Matrix3d::Identity();
      // y = c + dR (q − c) + τ in the old head frame: x = R y + t.
      const Eigen::Vector3d dt = centroid_ + p.tail<3>() - dR * centroid_;
      t = R * dt + t;
      R = R * dR;
      for (std::size_t k = 0; k < K; ++k) {
        if (valid_[k]) frame_[k] = R.transpose() * (captured_[k] - t);
      }
      for (std::size_t k = 0; k < K; ++k) {
        fit_motion_.segment<3>(static_cast<Eigen::Index>(3 * k)) = frame_[k] - neutral_[k];
      }
      explained_.noalias() = actor_model_ * fit_motion_;
      for (std::size_t k = 0; k < K; ++k) {
        if (!valid_[k]) {
          frame_[k] = neutral_[k] + explained_.segment<3>(static_cast<Eigen::Index>(3 * k));
        }
      }
    }
    result.head_pose.R = R;
    result.head_pose.t = t;
  }

  for (std::size_t k = 0; k < K; ++k) {
    Eigen::Vector3d m = frame_[k] - neutral_[k];
    if (m.squaredNorm() < motion_floor_squared_) m.setZero();
    const Eigen::Vector3d m1 = R_[k] * m;
    const Eigen::Vector3f m1f = m1.cast<float>();
    // Finite doubles can still overflow float; such a marker is not moved.
    const bool ok = m1f.allFinite();
    for (int c = 0; c < 3; ++c) motion_[3 * k + static_cast<std::size_t>(c)] = ok ? m1f[c] : 0.0f;
  }
  kernel_.apply(motion_, out);

  if (options_.apply_head_pose) {
    // Scalar on purpose: a plain loop the compiler keeps in registers, one vertex at a time.
    const Eigen::Matrix3f R = result.head_pose.R.cast<float>();
    const Eigen::Vector3f t = result.head_pose.t.cast<float>();
    float* o = out.data();
    for (std::size_t v = 0; v < rig.vertex_count; ++v, o += 3) {
      const float x = o[0];
      const float y = o[1];
      const float z = o[2];
      o[0] = R(0, 0) * x + R(0, 1) * y + R(0, 2) * z + t[0];
      o[1] = R(1, 0) * x + R(1, 1) * y + R(1, 2) * z + t[1];
      o[2] = R(2, 0) * x + R(2, 1) * y + R(2, 2) * z + t[2];
    }
  }
  return result;
}

}  // namespace facerelay
