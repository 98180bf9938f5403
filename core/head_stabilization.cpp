#include "core/head_stabilization.h"

#include <cmath>
#include <string>

#include <Eigen/LU>
#include <Eigen/SVD>

#include "core/errors.h"

namespace facerelay {

namespace {

bool is_finite(const Eigen::Vector3d& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z());
}

}  // namespace

std::optional<RigidTransform> rigid_fit(std::span<const Eigen::Vector3d> source,
                                        std::span<const Eigen::Vector3d> target,
                                        std::span<const double> weights,
                                        const RigidFitOptions& options) {
  if (source.size() != target.size()) {
    throw InvalidInputError("rigid_fit: " + std::to_string(source.size()) + " source points but " +
                            std::to_string(target.size()) + " target points");
  }
  if (!weights.empty() && weights.size() != source.size()) {
    throw InvalidInputError("rigid_fit: " + std::to_string(weights.size()) + " weights for " +
                            std::to_string(source.size()) + " points");
  }
  const auto weight = [&](std::size_t i) { return weights.empty() ? 1.0 : weights[i]; };

  // Two passes over the points: weighted centroids, then the centred cross-covariance
  // (centring before the products keeps far-from-origin data accurate).
  double weight_sum = 0.0;
  std::size_t used = 0;
  Eigen::Vector3d source_mean = Eigen::Vector3d::Zero();
  Eigen::Vector3d target_mean = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < source.size(); ++i) {
    const double w = weight(i);
    if (!(w >= 0.0) || !std::isfinite(w)) {
      throw InvalidInputError("rigid_fit: weight " + std::to_string(i) + " is " +
                              std::to_string(w));
    }
    if (w == 0.0 || !is_finite(source[i]) || !is_finite(target[i])) continue;
    weight_sum += w;
    ++used;
    source_mean += w * source[i];
    target_mean += w * target[i];
  }
  if (used < 3) return std::nullopt;
  source_mean /= weight_sum;
  target_mean /= weight_sum;

  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < source.size(); ++i) {
    const double w = weight(i);
    if (w == 0.0 || !is_finite(source[i]) || !is_finite(target[i])) continue;
    H.noalias() += w * (source[i] - source_mean) * (target[i] - target_mean).transpose();
  }

  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d& sigma = svd.singularValues();
  if (!(sigma(1) > options.min_singular_ratio * sigma(0))) return std::nullopt;

  // With rank(H) ≥ 2 the proper rotation is unique; flipping the last singular
  // direction turns the best orthogonal matrix into the best rotation when the data
  // prefer a reflection (or when σ3 = 0 and the sign is free).
  const Eigen::Matrix3d& U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Vector3d signs(1.0, 1.0, (V * U.transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  RigidTransform fit;
  fit.R = V * signs.asDiagonal() * U.transpose();
  fit.t = target_mean - fit.R * source_mean;
  return fit;
}

HeadStabilizer::HeadStabilizer(std::span<const Eigen::Vector3d> neutral_markers,
                               std::span<const int> rigid_markers, const RigidFitOptions& options)
    : marker_count_(neutral_markers.size()),
      rigid_markers_(rigid_markers.begin(), rigid_markers.end()),
      options_(options) {
  std::vector<std::uint8_t> seen(marker_count_, 0);
  for (const int m : rigid_markers_) {
    if (m < 0 || static_cast<std::size_t>(m) >= marker_count_) {
      throw InvalidInputError("HeadStabilizer: rigid marker index " + std::to_string(m) +
                              " is not below the marker count " + std::to_string(marker_count_));
    }
    if (seen[static_cast<std::size_t>(m)] != 0) {
      throw InvalidInputError("HeadStabilizer: rigid marker index " + std::to_string(m) +
                              " is repeated");
    }
    seen[static_cast<std::size_t>(m)] = 1;
    if (!is_finite(neutral_markers[static_cast<std::size_t>(m)])) {
      throw InvalidInputError("HeadStabilizer: neutral rigid marker " + std::to_string(m) +
                              " is not finite");
    }
    neutral_rigid_.push_back(neutral_markers[static_cast<std::size_t>(m)]);
  }
  // The neutral fitted onto itself must work, or no frame ever will.
  if (!rigid_fit(neutral_rigid_, neutral_rigid_, {}, options_)) {
    throw InvalidInputError("HeadStabilizer: the " + std::to_string(neutral_rigid_.size()) +
                            " neutral rigid markers are fewer than three or collinear");
  }
  frame_rigid_.resize(neutral_rigid_.size());
  weights_.resize(neutral_rigid_.size());
}

const RigidTransform& HeadStabilizer::stabilize(std::span<const Eigen::Vector3d> markers,
                                                std::span<const std::uint8_t> validity) {
  if (markers.size() != marker_count_ || (!validity.empty() && validity.size() != marker_count_)) {
    throw InvalidInputError("HeadStabilizer::stabilize: " + std::to_string(markers.size()) +
                            " markers and " + std::to_string(validity.size()) +
                            " validity flags for a layout of " + std::to_string(marker_count_));
  }
  for (std::size_t k = 0; k < rigid_markers_.size(); ++k) {
    const auto m = static_cast<std::size_t>(rigid_markers_[k]);
    frame_rigid_[k] = markers[m];
    weights_[k] = (validity.empty() || validity[m] != 0) ? 1.0 : 0.0;
  }
  if (const auto fit = rigid_fit(neutral_rigid_, frame_rigid_, weights_, options_)) {
    pose_ = *fit;
    last_fit_succeeded_ = true;
  } else {
    last_fit_succeeded_ = false;
    ++failed_fit_count_;
  }
  return pose_;
}

void HeadStabilizer::to_head_frame(std::span<const Eigen::Vector3d> markers,
                                   std::span<Eigen::Vector3d> out) const {
  if (markers.size() != out.size()) {
    throw InvalidInputError("HeadStabilizer::to_head_frame: " + std::to_string(markers.size()) +
                            " markers but room for " + std::to_string(out.size()));
  }
  const Eigen::Matrix3d Rt = pose_.R.transpose();
  for (std::size_t i = 0; i < markers.size(); ++i) out[i] = Rt * (markers[i] - pose_.t);
}

}  // namespace facerelay
