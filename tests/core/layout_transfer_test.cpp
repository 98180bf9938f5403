// Placing ict39 on heads of another topology (issue 12): the ICT neutral and the kit's two
// target identities, each retopologized (40% of triangles split in three, vertices
// renumbered), with the template = the generic neutral. The true place of marker m on an
// identity is that identity's vertex at ict39's vertex id (same ICT topology).

#include "core/layout_transfer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/face_landmarks.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/retopology.h"
#include "spherical_meshes.h"
#include "test_data.h"
#include "test_meshes.h"

namespace facerelay {
namespace {

struct Kit {
  PolygonMesh neutral = read_obj(test::ict_kit() / "generic_neutral_mesh.obj");
  MarkerLayout layout = read_marker_layout(test::ict_kit() / "markers/ict39.json");
  FaceLandmarks landmarks = read_face_landmarks(test::ict_kit() / "markers/ict_landmarks.json");
};

const Kit& kit() {
  static const Kit k;
  return k;
}

/// Placement errors (mm) of `t` on `head` (cm) against `truth` (cm, ICT topology) through
/// `new_vertex`; prints the figures.
std::vector<double> placement_errors_mm(const std::string& what, const LayoutTransfer& t,
                                        const PolygonMesh& head, const Vertices& truth) {
  std::vector<double> errors;
  std::vector<std::pair<double, std::string>> worst;
  for (std::size_t k = 0; k < t.markers.size(); ++k) {
    const PlacedMarker& m = t.markers[k];
    const double e = 10.0 * (head.V.row(m.vertex) - truth.row(m.template_vertex)).norm();
    errors.push_back(e);
    worst.emplace_back(e, m.name);
  }
  std::vector<double> sorted = errors;
  std::sort(sorted.begin(), sorted.end());
  std::sort(worst.rbegin(), worst.rend());
  const auto at = [&](double q) {
    return sorted[static_cast<std::size_t>(q * static_cast<double>(sorted.size() - 1) + 0.5)];
  };
  std::printf("%s: placement error p50 %.2f mm, p95 %.2f mm, max %.2f mm; worst", what.c_str(),
              at(0.5), at(0.95), sorted.back());
  for (std::size_t k = 0; k < 5; ++k)
    std::printf(" %s %.2f", worst[k].second.c_str(), worst[k].first);
  std::printf(
      "\n  similarity p90 %.2f mm, fit %d steps, %s, matched %.1f%%, face %zu vertices, %.1f s + "
      "%.1f s\n",
      t.similarity_p90_mm, t.fit.steps, t.fit.is_converged ? "converged" : "NOT converged",
      100.0 * t.fit.matched_fraction, t.face_vertices, t.alignment_s, t.fit_s);
  for (const UsedLandmark& l : t.landmarks)
    std::printf("  landmark %s %.2f mm\n", l.name.c_str(), l.residual_mm);
  for (const std::string& r : transfer_refusals(t)) std::printf("  refusal: %s\n", r.c_str());
  return errors;
}

TEST(LayoutTransfer, SameSurfaceOtherTopologyLandsOnTheTrueVertices) {
  const Kit& k = kit();
  const Retopology other = retopologize(k.neutral, {.split_fraction = 0.4, .seed = 5});
  const LayoutTransfer t = transfer_layout(k.neutral, Units::Centimetres, k.layout, k.landmarks,
                                           other.mesh, Units::Centimetres, {});
  placement_errors_mm("neutral retopologized", t, other.mesh, k.neutral.V);
  EXPECT_TRUE(transfer_refusals(t).empty());
  for (const PlacedMarker& m : t.markers) {
    EXPECT_EQ(m.vertex, other.new_vertex[static_cast<std::size_t>(m.template_vertex)]) << m.name;
  }
}

void identity_case(const std::string& name) {
  const Kit& k = kit();
  const PolygonMesh identity = read_obj(test::ict_kit() / ("identities/" + name + ".obj"));
  const Retopology other = retopologize(identity, {.split_fraction = 0.4, .seed = 11});
  const LayoutTransfer t = transfer_layout(k.neutral, Units::Centimetres, k.layout, k.landmarks,
                                           other.mesh, Units::Centimetres, {});
  const std::vector<double> errors =
      placement_errors_mm(name + " retopologized", t, other.mesh, identity.V);
  EXPECT_TRUE(transfer_refusals(t).empty());
  std::vector<double> sorted = errors;
  std::sort(sorted.begin(), sorted.end());
  // Measured (README, "Markers placed for you"): p95 3.8 mm on target_b, 4.2 mm on target_a;
  // the target is 2 mm. These bounds catch a regression, not the target.
  EXPECT_LT(sorted[static_cast<std::size_t>(0.95 * static_cast<double>(sorted.size() - 1) + 0.5)],
            5.0);
  EXPECT_LT(sorted.back(), 8.0);
}

TEST(LayoutTransfer, TargetB) { identity_case("target_b"); }
TEST(LayoutTransfer, TargetA) { identity_case("target_a"); }

}  // namespace
}  // namespace facerelay
