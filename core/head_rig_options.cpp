#include "core/head_rig_options.h"

#include <algorithm>
#include <string>
#include <vector>

namespace facerelay {
namespace {

/// The vertices of every part of `kind`, ascending.
std::vector<int> vertices_of(const HeadAnalysis& analysis, PartKind kind) {
  std::vector<int> vertices;
  for (const HeadPart& part : analysis.parts) {
    if (part.kind == kind)
      vertices.insert(vertices.end(), part.vertices.begin(), part.vertices.end());
  }
  std::sort(vertices.begin(), vertices.end());
  return vertices;
}

void add_rule(RigBuildOptions& options, PartFollow follow, std::vector<int> vertices) {
  if (vertices.empty()) return;
  PartRule rule;
  rule.follow = follow;
  rule.vertices = std::move(vertices);
  options.parts.push_back(std::move(rule));
}

}  // namespace

RigBuildOptions head_rig_build_options(const PolygonMesh& mesh, const MarkerLayout& layout,
                                       const HeadAnalysis& analysis) {
  RigBuildOptions options;
  options.surface.excluded_vertices = analysis.excluded;
  const auto has = [&](const std::string& name) { return layout.marker_index(name) >= 0; };
  const auto position = [&](const std::string& name) -> Eigen::Vector3d {
    return mesh.V.row(layout.markers[static_cast<std::size_t>(layout.marker_index(name))].vertex)
        .transpose();
  };

  // The jaw.
  options.jaw.markers.clear();
  for (const char* name : {"CHIN_C", "LL_C"}) {
    if (has(name)) options.jaw.markers.emplace_back(name);
  }
  if (options.jaw.markers.empty() && !layout.lower_lip.empty()) {
    options.jaw.markers.push_back(layout.lower_lip[layout.lower_lip.size() / 2]);
  }
  double scale = 1.0;  // this head's lengths per kit centimetre
  const bool has_hinge = has("JAW_R_BACK") && has("JAW_L_BACK") && analysis.up.norm() > 0.0;
  if (has_hinge) {
    const Eigen::Vector3d right = position("JAW_R_BACK"), left = position("JAW_L_BACK");
    scale = (right - left).norm() / kIctJawBackWidthCm;
    options.jaw.hinge_markers = {"JAW_R_BACK", "JAW_L_BACK"};
    options.jaw.hinge_offset =
        scale * (kIctHingeUpCm * analysis.up - kIctHingeBackCm * analysis.forward);
  } else {
    options.jaw.hinge_markers.clear();
  }
  options.jaw.seed_distance = scale * JawOptions{}.seed_distance;

  // The parts: the sockets hang from the skin around them.
  add_rule(options, PartFollow::connected_skin, analysis.excluded);
  add_rule(options, PartFollow::still, vertices_of(analysis, PartKind::eyeball));
  std::vector<int> upper = vertices_of(analysis, PartKind::upper_mouth);
  std::vector<int> lower = vertices_of(analysis, PartKind::lower_mouth);
  std::vector<int> both = vertices_of(analysis, PartKind::mouth_both);
  if (!both.empty() && (upper.empty() || lower.empty())) {
    // No teeth to tell the two apart: split at the mouth corners' height.
    const Eigen::Vector3d centre =
        0.5 * (position(layout.mouth_corners[0]) + position(layout.mouth_corners[1]));
    for (const int v : both) {
      const bool is_above = (mesh.V.row(v).transpose() - centre).dot(analysis.up) > 0.0;
      (is_above ? upper : lower).push_back(v);
    }
    std::sort(upper.begin(), upper.end());
    std::sort(lower.begin(), lower.end());
    both.clear();
  }
  if (!both.empty()) {
    options.jaw.jaw_reference = lower;
    options.jaw.head_reference = upper;
  }
  add_rule(options, PartFollow::still, std::move(upper));
  add_rule(options, PartFollow::jaw, std::move(lower));
  add_rule(options, PartFollow::jaw_or_still, std::move(both));
  return options;
}

}  // namespace facerelay
