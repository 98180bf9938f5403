#include "core/rig_builder.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/evaluation.h"
#include "core/face_model.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/mesh_topology.h"
#include "core/obj.h"
#include "test_data.h"

namespace facerelay {
namespace {

/// The ICT model, ict39, the actor, the generic neutral and target_a, and the alex_rom_3
/// take, loaded once for the suite; rigs built on demand and kept.
class RigBuilder : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_ = std::make_unique<FaceModel>(test::ict_kit());
    layout_ =
        std::make_unique<MarkerLayout>(read_marker_layout(test::ict_kit() / "markers/ict39.json"));
    actor_ =
        std::make_unique<Vertices>(read_obj_vertices(test::ict_kit() / "identities/actor.obj"));
    neutral_ =
        std::make_unique<PolygonMesh>(read_obj(test::ict_kit() / "generic_neutral_mesh.obj"));
    target_ = std::make_unique<PolygonMesh>(read_obj(test::ict_kit() / "identities/target_a.obj"));
    take_ =
        std::make_unique<Take>(read_live_link_csv(test::data_path("takes/arkit/alex_rom_3.csv")));
  }
  static void TearDownTestSuite() {
    model_.reset();
    layout_.reset();
    actor_.reset();
    neutral_.reset();
    target_.reset();
    take_.reset();
  }

  static RigBuildOptions options(int smoothing, bool masks) {
    RigBuildOptions o = ict_rig_build_options();
    o.smoothing_iterations = smoothing;
    o.apply_lip_masks = masks;
    return o;
  }
  static BuildResult build(const PolygonMesh& mesh, int smoothing, bool masks) {
    BuildResult r = build_weights(mesh, *layout_, options(smoothing, masks));
    const RigBuildTimings& t = r.timings;
    std::cout << "build (smoothing " << smoothing << ", masks " << masks << "): total " << t.total
              << " s = prepare " << t.prepare << " + sphere " << t.parameterize << " ("
              << r.sphere_iterations << " iterations) + locate " << t.locate << " + lips " << t.lips
              << " + smooth " << t.smooth << " + parts " << t.parts << "; " << r.W.nonZeros()
              << " non-zeros, " << r.folded << " folded, " << r.mask_fallbacks
              << " mask fallbacks\n";
    return r;
  }
  static void expect_invariants(const BuildResult& r, const PolygonMesh& mesh) {
    ASSERT_EQ(r.W.rows(), mesh.V.rows());
    ASSERT_EQ(r.W.cols(), static_cast<Eigen::Index>(layout_->markers.size()));
    EXPECT_EQ(r.folded, 0);
    int inside = 0;
    for (Eigen::Index v = 0; v < r.W.rows(); ++v) {
      const auto u = static_cast<std::size_t>(v);
      if (r.vertex_class[u] != VertexClass::inside) continue;
      ++inside;
      double sum = 0.0;
      for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(r.W, v); it; ++it) {
        EXPECT_GE(it.value(), 0.0) << v;
        sum += it.value();
      }
      EXPECT_NEAR(sum, 1.0, 1e-6) << v;
    }
    EXPECT_GT(inside, 2000);
    for (std::size_t k = 0; k < layout_->markers.size(); ++k) {
      const int v = layout_->markers[k].vertex;
      EXPECT_EQ(r.row_source[static_cast<std::size_t>(v)], RowSource::marker) << v;
      ASSERT_EQ(r.W.row(v).nonZeros(), 1) << layout_->markers[k].name;
      EXPECT_EQ(r.W.coeff(v, static_cast<Eigen::Index>(k)), 1.0) << layout_->markers[k].name;
    }
  }

  static std::unique_ptr<FaceModel> model_;
  static std::unique_ptr<MarkerLayout> layout_;
  static std::unique_ptr<Vertices> actor_;
  static std::unique_ptr<PolygonMesh> neutral_;
  static std::unique_ptr<PolygonMesh> target_;
  static std::unique_ptr<Take> take_;
};

std::unique_ptr<FaceModel> RigBuilder::model_;
std::unique_ptr<MarkerLayout> RigBuilder::layout_;
std::unique_ptr<Vertices> RigBuilder::actor_;
std::unique_ptr<PolygonMesh> RigBuilder::neutral_;
std::unique_ptr<PolygonMesh> RigBuilder::target_;
std::unique_ptr<Take> RigBuilder::take_;

TEST_F(RigBuilder, GenericNeutralIsFoldFreeWithUnitRowsInsideAndOneHotMarkers) {
  expect_invariants(build(*neutral_, 2, true), *neutral_);
}

TEST_F(RigBuilder, TargetAUnitRowsInsideBeforeAndAfterSmoothing) {
  const BuildResult raw = build(*target_, 0, true);
  expect_invariants(raw, *target_);
  const BuildResult smoothed = build(*target_, 2, true);
  expect_invariants(smoothed, *target_);
  EXPECT_EQ(raw.vertex_class, smoothed.vertex_class);
  EXPECT_GT((Eigen::MatrixXd(raw.W) - Eigen::MatrixXd(smoothed.W)).cwiseAbs().maxCoeff(), 1e-3);
}

TEST_F(RigBuilder, PartsFollowTheirRules) {
  const BuildResult r = build(*target_, 0, false);
  const Eigen::Index chin = layout_->marker_index("CHIN_C");
  for (const int v : {14062, 17038, 19247, 21450}) {
    EXPECT_EQ(r.row_source[static_cast<std::size_t>(v)], RowSource::part_marker) << v;
    EXPECT_EQ(r.W.row(v).nonZeros(), 1) << v;
    EXPECT_EQ(r.W.coeff(v, chin), 1.0) << v;
  }
  for (const int v : {17039, 19246, 21451, 24590}) {
    EXPECT_EQ(r.row_source[static_cast<std::size_t>(v)], RowSource::still) << v;
    EXPECT_EQ(r.W.row(v).nonZeros(), 0) << v;
  }
  for (const int v : {11248, 14061, 24591, 26718}) {
    const int s = r.source_vertex[static_cast<std::size_t>(v)];
    ASSERT_GE(s, 0) << v;
    EXPECT_LE(s, 11247) << v;
    EXPECT_EQ((Eigen::MatrixXd(r.W.row(v)) - Eigen::MatrixXd(r.W.row(s))).norm(), 0.0) << v;
  }
}

TEST_F(RigBuilder, LipMasksKeepTheLipsApart) {
  const BuildResult r = build(*target_, 2, true);
  // Measure the crossing test's known weakness near the corners: lower-lip markers
  // and the inner lip centres, and how many reached vertices each side holds.
  int upper = 0, lower = 0;
  for (std::size_t v = 0; v < r.lip_side.size(); ++v) {
    if (!r.lip_reached[v]) continue;
    (r.lip_side[v] == LipSide::Upper ? upper : lower) += 1;
  }
  std::cout << "lip sides: " << upper << " upper, " << lower << " lower; 5533 "
            << (r.lip_side[5533] == LipSide::Upper ? "upper" : "lower") << ", 5517 "
            << (r.lip_side[5517] == LipSide::Upper ? "upper" : "lower") << "\n";
  EXPECT_EQ(r.lip_side[5533], LipSide::Upper);
  EXPECT_EQ(r.lip_side[5517], LipSide::Lower);
  // Lower-lip vertices carry no upper-lip marker weight and vice versa.
  const std::vector<int> upper_keys = layout_->indices(layout_->upper_lip);
  const std::vector<int> lower_keys = layout_->indices(layout_->lower_lip);
  for (Eigen::Index v = 0; v <= 11247; ++v) {
    const auto u = static_cast<std::size_t>(v);
    if (!r.lip_reached[u] || r.row_source[u] != RowSource::skin) continue;
    const std::vector<int>& forbidden = r.lip_side[u] == LipSide::Lower ? upper_keys : lower_keys;
    for (const int k : forbidden) EXPECT_EQ(r.W.coeff(v, k), 0.0) << v;
  }
}

TEST_F(RigBuilder, BiharmonicInsideChangesOnlyInsideRowsAndKeepsUnitRowsAndMasks) {
  RigBuildOptions off = options(2, true);
  off.biharmonic_inside = false;
  const BuildResult plain = build_weights(*target_, *layout_, off);
  const BuildResult refined = build(*target_, 2, true);  // the default refines
  ASSERT_TRUE(options(2, true).biharmonic_inside);
  expect_invariants(refined, *target_);
  EXPECT_EQ(plain.vertex_class, refined.vertex_class);
  const Eigen::MatrixXd a(plain.W), b(refined.W);
  int changed = 0;
  for (Eigen::Index v = 0; v <= 11247; ++v) {
    const auto u = static_cast<std::size_t>(v);
    if (refined.row_source[u] != RowSource::skin) continue;
    const double difference = (a.row(v) - b.row(v)).cwiseAbs().maxCoeff();
    if (refined.vertex_class[u] != VertexClass::inside) {
      EXPECT_EQ(difference, 0.0) << v;  // band and unmoved rows are held
    } else if (difference > 1e-3) {
      ++changed;
    }
  }
  EXPECT_GT(changed, 1000);
  // The mouth's rim (skin boundary vertices the lip masks reach) is held.
  int rim = 0;
  for (const auto& loop : boundary_loops(skin_triangles(*target_, 11247))) {
    for (const int v : loop) {
      const auto u = static_cast<std::size_t>(v);
      if (!refined.lip_reached[u] || refined.row_source[u] != RowSource::skin) continue;
      ++rim;
      EXPECT_EQ((a.row(v) - b.row(v)).norm(), 0.0) << v;
    }
  }
  EXPECT_GT(rim, 20);
  // The masks: no upper-lip weight on the lower lip and vice versa.
  const std::vector<int> upper_keys = layout_->indices(layout_->upper_lip);
  const std::vector<int> lower_keys = layout_->indices(layout_->lower_lip);
  for (Eigen::Index v = 0; v <= 11247; ++v) {
    const auto u = static_cast<std::size_t>(v);
    if (!refined.lip_reached[u] || refined.row_source[u] != RowSource::skin) continue;
    const std::vector<int>& forbidden =
        refined.lip_side[u] == LipSide::Lower ? upper_keys : lower_keys;
    for (const int k : forbidden) EXPECT_EQ(b(v, k), 0.0) << v;
  }
}

TEST_F(RigBuilder, RejectsALayoutWithoutKeyTriangles) {
  MarkerLayout bare = *layout_;
  bare.key_triangles.clear();
  EXPECT_THROW(build_weights(*target_, bare, ict_rig_build_options()), InvalidInputError);
  RigBuildOptions bad = ict_rig_build_options("NO_SUCH_MARKER");
  EXPECT_THROW(build_weights(*target_, *layout_, bad), InvalidInputError);
}

std::vector<LinearMap> method_maps(const std::vector<std::pair<int, bool>>& variants,
                                   const PolygonMesh& target, const MarkerLayout& layout) {
  std::vector<LinearMap> maps;
  for (const auto& [smoothing, masks] : variants) {
    RigBuildOptions o = ict_rig_build_options();
    o.smoothing_iterations = smoothing;
    o.apply_lip_masks = masks;
    maps.push_back({"method_s" + std::to_string(smoothing) + (masks ? "_masks" : "_nomasks"),
                    Eigen::MatrixXd(build_weights(target, layout, o).W)});
  }
  return maps;
}

TEST_F(RigBuilder, BeatsDoingNothingOnTheFirst300FramesOfAlexRom3) {
  std::vector<LinearMap> maps = baseline_maps(*target_, *layout_);
  for (LinearMap& m : method_maps({{2, true}}, *target_, *layout_)) maps.push_back(std::move(m));
  EvaluationOptions options;
  options.frame_count = 300;
  const std::vector<Accuracy> results =
      evaluate_linear_maps(*model_, *layout_, *actor_, target_->V, *take_, maps, options);
  for (const Accuracy& a : results) std::cout << a.to_json() << "\n";
  const Accuracy& method = results.back();
  EXPECT_GT(method.frames, 250u);
  EXPECT_LT(method.rel_rms_narrow, 1.0);
  EXPECT_LT(method.rel_rms_skin, 1.0);
}

// The whole take, and the variants of smoothing and lip masks, are commands, not tests:
// scripts/eval.sh target_a variants. Measured (rel_rms_narrow, lip_gap_p95_mm), 4,030
// frames, identity retargeting, band of two key edges. With biharmonic_inside (the
// default), lip masks, 0/2/5 sweeps: 0.415, 2.44; 0.409, 2.43; 0.407, 2.40; without masks
// (no held rim): 0.384, 4.65; 0.381, 4.67; 0.380, 4.67. Baselines: nearest marker 0.564,
// 5.3; RBF 0.475, 31.8; biharmonic 0.371, 2.5.

}  // namespace
}  // namespace facerelay
