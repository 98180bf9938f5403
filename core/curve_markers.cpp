#include "core/curve_markers.h"

#include <algorithm>
#include <cmath>

#include "core/errors.h"
#include "core/live_link_csv.h"

namespace facerelay {

namespace {

int curve_index(const std::vector<std::string>& names, const std::string& name) {
  const auto found = std::find(names.begin(), names.end(), name);
  return found == names.end() ? -1 : static_cast<int>(found - names.begin());
}

}  // namespace

CurveMarkers::CurveMarkers(const FaceModel& model, const MarkerLayout& layout,
                           const Vertices& actor, const std::vector<std::string>& curve_names,
                           HeadMotion head_motion)
    : curve_count_(curve_names.size()), expression_count_(model.expression_count()) {
  layout.check(model.vertex_count());
  if (static_cast<std::size_t>(actor.rows()) != model.vertex_count()) {
    throw InvalidInputError("CurveMarkers: the actor has " + std::to_string(actor.rows()) +
                            " vertices, the model " + std::to_string(model.vertex_count()));
  }
  // The drives in arkit_to_ict() order, as expression_track() sums them.
  for (const auto& d : arkit_to_ict()) {
    const int e = model.expression_index(d.expression);
    if (e < 0) {
      throw InvalidInputError("CurveMarkers: the model has no expression '" + d.expression +
                              "' (driven by " + d.arkit + ")");
    }
    const int c = curve_index(curve_names, d.arkit);
    if (c >= 0) drives_.push_back({static_cast<std::size_t>(c), static_cast<std::size_t>(e)});
  }
  if (drives_.empty()) {
    throw InvalidInputError("CurveMarkers: none of the " + std::to_string(curve_names.size()) +
                            " curves is an ARKit blendshape");
  }
  switch (head_motion) {
    case HeadMotion::None:
      break;
    case HeadMotion::Take:
      yaw_ = curve_index(curve_names, "HeadYaw");
      pitch_ = curve_index(curve_names, "HeadPitch");
      roll_ = curve_index(curve_names, "HeadRoll");
      if (yaw_ < 0 || pitch_ < 0 || roll_ < 0) {
        throw InvalidInputError(
            "CurveMarkers: head motion from the curves needs HeadYaw, HeadPitch and HeadRoll");
      }
      break;
    case HeadMotion::Synthetic:
      throw InvalidInputError("CurveMarkers: synthetic head motion is synth()'s, not a live one");
  }
  pivot_ = head_pivot(actor);

  const std::size_t M = layout.markers.size();
  const auto rows = static_cast<Eigen::Index>(M);
  marker_names_.reserve(M);
  actor_rows_.resize(rows, 3);
  deltas_.resize(3 * rows, static_cast<Eigen::Index>(expression_count_));
  for (std::size_t m = 0; m < M; ++m) {
    const LayoutMarker& marker = layout.markers[m];
    marker_names_.push_back(marker.name);
    const auto i = static_cast<Eigen::Index>(m);
    actor_rows_.row(i) = actor.row(marker.vertex);
    deltas_.middleRows(3 * i, 3) = model.deltas().middleRows(3 * Eigen::Index{marker.vertex}, 3);
  }
}

bool CurveMarkers::frame(std::span<const double> curves, std::vector<double>& weights,
                         Vertices& out) const {
  if (curves.size() != curve_count_) {
    throw InvalidInputError("CurveMarkers::frame: " + std::to_string(curves.size()) +
                            " curves, expected " + std::to_string(curve_count_));
  }
  weights.assign(expression_count_, 0.0);
  for (const Drive& d : drives_) {
    const double value = curves[d.curve];
    if (!std::isfinite(value)) return false;
    weights[d.expression] += value;
  }
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  if (yaw_ >= 0) {
    const double a = curves[static_cast<std::size_t>(yaw_)];
    const double b = curves[static_cast<std::size_t>(pitch_)];
    const double c = curves[static_cast<std::size_t>(roll_)];
    if (std::isfinite(a) && std::isfinite(b) && std::isfinite(c)) pose = head_pose(a, b, c, pivot_);
  }
  const Eigen::Index M = actor_rows_.rows();
  if (out.rows() != M) out.resize(M, 3);
  // The sums of FaceModel::evaluate_at, in its order, so that the result is synth()'s.
  for (Eigen::Index i = 0; i < M; ++i) {
    double p[3] = {actor_rows_(i, 0), actor_rows_(i, 1), actor_rows_(i, 2)};
    for (std::size_t e = 0; e < expression_count_; ++e) {
      const double w = weights[e];
      if (w == 0.0) continue;
      const auto col = static_cast<Eigen::Index>(e);
      for (int c = 0; c < 3; ++c) p[c] += w * static_cast<double>(deltas_(3 * i + c, col));
    }
    const Eigen::Vector3d moved = pose * Eigen::Vector3d(p[0], p[1], p[2]);
    out.row(i) = moved.transpose();
  }
  return true;
}

}  // namespace facerelay
