#include "core/rig_builder.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <limits>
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
#include "core/rig.h"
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
  // The lower teeth turn with the jaw, read from CHIN_C and LL_C (the gums' split is
  // checked against the kit below); the back teeth, near the hinge, move less than the
  // chin: their weights sum to less than one, the rest going to the still hinge.
  const Eigen::Index lip = layout_->marker_index("LL_C");
  for (const int v : {19247, 21450}) {
    EXPECT_EQ(r.row_source[static_cast<std::size_t>(v)], RowSource::jaw) << v;
    double sum = 0.0;
    for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(r.W, v); it; ++it) {
      EXPECT_TRUE(it.col() == chin || it.col() == lip) << v << " " << it.col();
      sum += it.value();
    }
    EXPECT_GT(sum, 0.2) << v;
    EXPECT_LT(sum, 0.9) << v;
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

TEST_F(RigBuilder, RejectsAnUnknownPartMarker) {
  RigBuildOptions bad = ict_rig_build_options("NO_SUCH_MARKER");
  EXPECT_THROW(build_weights(*target_, *layout_, bad), InvalidInputError);
  RigBuildOptions bad_hinge = ict_rig_build_options();
  bad_hinge.jaw.hinge_markers = {"JAW_R_BACK"};
  EXPECT_THROW(build_weights(*target_, *layout_, bad_hinge), InvalidInputError);
}

// The same head in millimetres: the ICT options' lengths follow the unit, and the method
// is scale-free, so the weights are the centimetre head's.
TEST_F(RigBuilder, IctOptionsInMillimetresBuildTheSameWeightsOnTheHeadInMillimetres) {
  const RigBuildOptions cm = ict_rig_build_options();
  const RigBuildOptions mm = ict_rig_build_options("CHIN_C", Units::Millimetres);
  EXPECT_EQ(mm.jaw.hinge_offset, 10.0 * cm.jaw.hinge_offset);
  EXPECT_EQ(mm.jaw.seed_distance, 10.0 * cm.jaw.seed_distance);
  EXPECT_EQ(ict_rig_build_options("CHIN_C", Units::Metres).jaw.hinge_offset,
            0.01 * cm.jaw.hinge_offset);
  PolygonMesh millimetres = *target_;
  millimetres.V *= 10.0;
  const BuildResult a = build_weights(*target_, *layout_, cm);
  const BuildResult b = build_weights(millimetres, *layout_, mm);
  ASSERT_EQ(a.W.rows(), b.W.rows());
  const double difference = Eigen::MatrixXd(a.W - b.W).cwiseAbs().maxCoeff();
  std::cout << "max |W_cm - W_mm| = " << difference << "\n";
  EXPECT_LT(difference, 1e-6);
}

// The optical layout: no key mesh (the automatic one is built on the sphere), no jaw-back
// markers (the jaw parts translate with the chin).
TEST_F(RigBuilder, AnimFaceLayoutGetsTheAutomaticKeyMeshAndAHingelessJaw) {
  const MarkerLayout layout = read_marker_layout(test::ict_kit() / "markers/animface41.json");
  ASSERT_TRUE(layout.key_triangles.empty());
  RigBuildOptions o = ict_rig_build_options();
  o.jaw.markers = {"Chin"};
  o.jaw.hinge_markers.clear();
  const BuildResult r = build_weights(*target_, layout, o);
  EXPECT_EQ(r.folded, 0);
  ASSERT_GT(r.key_triangles.rows(), 40);
  const int chin = layout.marker_index("Chin");
  int jaw_rows = 0;
  for (std::size_t v = 0; v < r.row_source.size(); ++v) {
    if (r.row_source[v] != RowSource::jaw) continue;
    ++jaw_rows;
    const auto row = static_cast<Eigen::Index>(v);
    EXPECT_DOUBLE_EQ(r.W.coeff(row, chin), 1.0) << v;
    EXPECT_DOUBLE_EQ(r.W.row(row).sum(), 1.0) << v;
  }
  EXPECT_GE(jaw_rows, 21450 - 19247 + 1);  // at least the lower teeth
  const Rig rig = make_rig(*target_, layout, r, "target_a");
  EXPECT_TRUE(rig.key_triangles == r.key_triangles);
}

/// The sub-mesh test's figures on one expression e of the kit, with the target as its
/// own actor and identity retargeting: the markers move by Δ_e at their vertices, the rig
/// moves vertex v by Σ_k W(v, k) Δ_e(marker k), the truth is Δ_e(v).
struct PartFigures {
  double rel_rms = 0.0;  ///< sqrt(Σ|p − g|² / Σ|g|²) over the vertices
  double max_mm = 0.0;   ///< the largest vertex error, mm (the kit is in cm)
};

Vertices rig_motion(const BuildResult& r, const MarkerLayout& layout, const Vertices& delta) {
  Eigen::MatrixXd M(static_cast<Eigen::Index>(layout.markers.size()), 3);
  for (std::size_t k = 0; k < layout.markers.size(); ++k)
    M.row(static_cast<Eigen::Index>(k)) = delta.row(layout.markers[k].vertex);
  return r.W * M;
}

PartFigures part_figures(const Vertices& motion, const Vertices& delta,
                         const std::vector<int>& vertices) {
  double error = 0.0, truth = 0.0;
  PartFigures f;
  for (const int v : vertices) {
    const double e = (motion.row(v) - delta.row(v)).squaredNorm();
    error += e;
    truth += delta.row(v).squaredNorm();
    f.max_mm = std::max(f.max_mm, 10.0 * std::sqrt(e));
  }
  f.rel_rms = std::sqrt(error / truth);
  return f;
}

/// Lower-teeth vertices in front of the lower lip: the teeth vertices near the midline
/// (|x| < 1.5 cm) with skin (input vertices 0 … 11247, on the face: z > 8 cm) within
/// 0.25 cm in x and y, whose z is beyond the front-most such skin vertex's. A tooth seen
/// through the open mouth has no skin over it and does not count.
int teeth_in_front_of_lip(const Vertices& X) {
  int count = 0;
  for (int t = 19247; t <= 21450; ++t) {
    if (std::abs(X(t, 0)) > 1.5) continue;
    double front = -std::numeric_limits<double>::infinity();
    for (int s = 0; s <= 11247; ++s) {
      if (X(s, 2) < 8.0 || std::abs(X(s, 0) - X(t, 0)) > 0.25 || std::abs(X(s, 1) - X(t, 1)) > 0.25)
        continue;
      front = std::max(front, X(s, 2));
    }
    if (X(t, 2) > front && front > -std::numeric_limits<double>::infinity()) ++count;
  }
  return count;
}

// Sub-meshes (step 7): the lower teeth, lower gums and tongue turn with the jaw about its
// hinge (JawOptions) instead of copying the chin marker's motion; the upper teeth and the
// eyeballs stay with the head. Checked against the kit's own jaw and mouth expressions.
TEST_F(RigBuilder, JawPartsTurnAboutTheHingeAndStayBehindTheLowerLip) {
  const BuildResult jaw = build(*target_, 2, true);
  RigBuildOptions chin_options = options(2, true);
  for (PartRule& rule : chin_options.parts) {
    if (rule.follow == PartFollow::jaw || rule.follow == PartFollow::jaw_or_still) {
      rule.follow = PartFollow::marker;  // the first version's rule, one-hot on CHIN_C
      rule.marker = "CHIN_C";
    }
  }
  const BuildResult chin = build_weights(*target_, *layout_, chin_options);
  std::vector<int> lower_teeth, upper_teeth, eyeballs, gums_moving, gums_still;
  for (int v = 19247; v <= 21450; ++v) lower_teeth.push_back(v);
  for (int v = 17039; v <= 19246; ++v) upper_teeth.push_back(v);
  for (int v = 21451; v <= 24590; ++v) eyeballs.push_back(v);
  const Vertices open =
      model_->delta(static_cast<std::size_t>(model_->expression_index("jawOpen")));
  for (int v = 14062; v <= 17038; ++v)  // the kit moves the lower gums and tongue only
    (open.row(v).norm() > 1e-3 ? gums_moving : gums_still).push_back(v);
  ASSERT_GT(gums_moving.size(), 1000u);
  ASSERT_GT(gums_still.size(), 1000u);
  // The jaw_or_still labels against the kit's split of the gums.
  int wrong_still = 0, wrong_jaw = 0;
  for (const int v : gums_moving)
    wrong_jaw += jaw.row_source[static_cast<std::size_t>(v)] != RowSource::jaw;
  for (const int v : gums_still)
    wrong_still += jaw.row_source[static_cast<std::size_t>(v)] != RowSource::still;
  std::cout << "gums: " << wrong_jaw << " of " << gums_moving.size()
            << " moving vertices not on the jaw, " << wrong_still << " of " << gums_still.size()
            << " still vertices not still\n";
  EXPECT_LT(wrong_jaw, static_cast<int>(gums_moving.size()) / 50);
  EXPECT_LT(wrong_still, static_cast<int>(gums_still.size()) / 8);
  for (const int v : lower_teeth)
    ASSERT_EQ(jaw.row_source[static_cast<std::size_t>(v)], RowSource::jaw);

  for (const char* name : {"jawOpen", "jawForward", "jawLeft", "jawRight", "mouthClose"}) {
    const Vertices delta = model_->delta(static_cast<std::size_t>(model_->expression_index(name)));
    const Vertices by_jaw = rig_motion(jaw, *layout_, delta);
    const Vertices by_chin = rig_motion(chin, *layout_, delta);
    const PartFigures teeth_jaw = part_figures(by_jaw, delta, lower_teeth);
    const PartFigures teeth_chin = part_figures(by_chin, delta, lower_teeth);
    const PartFigures gums_jaw = part_figures(by_jaw, delta, gums_moving);
    const PartFigures gums_chin = part_figures(by_chin, delta, gums_moving);
    std::cout << name << ": lower teeth rel RMS " << teeth_chin.rel_rms << " -> "
              << teeth_jaw.rel_rms << " (max " << teeth_chin.max_mm << " -> " << teeth_jaw.max_mm
              << " mm); lower gums and tongue " << gums_chin.rel_rms << " -> " << gums_jaw.rel_rms
              << " (max " << gums_chin.max_mm << " -> " << gums_jaw.max_mm << " mm)\n";
    // The upper teeth and eyeballs are still in every kit expression, and so in the rig.
    for (const std::vector<int>* still : {&upper_teeth, &eyeballs}) {
      for (const int v : *still) {
        ASSERT_LT(delta.row(v).norm(), 1e-4) << name << " " << v;  // the shapes' rounding
        ASSERT_EQ(by_jaw.row(v).norm(), 0.0) << name << " " << v;
      }
    }
    if (std::string(name) == "jawOpen") {
      // Measured: lower teeth 0.389 -> 0.187, lower gums and tongue 0.470 -> 0.217.
      EXPECT_LT(teeth_jaw.rel_rms, teeth_chin.rel_rms / 1.8);
      EXPECT_LT(gums_jaw.rel_rms, gums_chin.rel_rms / 1.8);
      EXPECT_LT(teeth_jaw.max_mm, 0.75 * teeth_chin.max_mm);
      // Whole rig at jawOpen 1.0: no lower tooth in front of the lower lip's skin.
      const Vertices X_jaw = target_->V + by_jaw;
      const Vertices X_chin = target_->V + by_chin;
      const Vertices X_true = target_->V + delta;
      const int poking_jaw = teeth_in_front_of_lip(X_jaw);
      const int poking_chin = teeth_in_front_of_lip(X_chin);
      std::cout << "jawOpen 1.0: lower-teeth vertices in front of the lower lip: truth "
                << teeth_in_front_of_lip(X_true) << ", one-hot chin " << poking_chin << ", jaw "
                << poking_jaw << "\n";
      EXPECT_EQ(poking_jaw, 0);
      // The front lower incisors (lower teeth within 1 cm of the midline): their front-most
      // point behind the inner lower-lip centre 5517, and where the truth puts it.
      const auto incisor_front = [](const Vertices& X) {
        Eigen::RowVector3d front(0.0, 0.0, -std::numeric_limits<double>::infinity());
        for (int t = 19247; t <= 21450; ++t) {
          if (std::abs(X(t, 0)) < 1.0 && X(t, 2) > front(2)) front = X.row(t);
        }
        return front;
      };
      const Eigen::RowVector3d front_jaw = incisor_front(X_jaw);
      const Eigen::RowVector3d front_chin = incisor_front(X_chin);
      const Eigen::RowVector3d front_true = incisor_front(X_true);
      std::cout << "jawOpen 1.0: front incisor (y, z) cm: truth " << front_true(1) << ", "
                << front_true(2) << "; one-hot chin " << front_chin(1) << ", " << front_chin(2)
                << "; jaw " << front_jaw(1) << ", " << front_jaw(2) << "; inner lower lip 5517 z "
                << X_jaw(5517, 2) << "\n";
      EXPECT_LT(front_jaw(2), X_jaw(5517, 2) - 0.1);
      EXPECT_LT((front_jaw - front_true).norm(), 0.5 * (front_chin - front_true).norm());
    }
  }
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
