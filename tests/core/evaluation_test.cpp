#include "core/evaluation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "core/face_model.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/mesh_topology.h"
#include "core/obj.h"
#include "test_data.h"

namespace facerelay {
namespace {

constexpr int kLastSkinVertex = 11247;

/// The ICT model, the ict39 layout, actor and target_a, and the three baselines for
/// target_a, loaded once for the suite.
class Evaluation : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_ = std::make_unique<FaceModel>(test::ict_kit());
    layout_ =
        std::make_unique<MarkerLayout>(read_marker_layout(test::ict_kit() / "markers/ict39.json"));
    actor_ =
        std::make_unique<Vertices>(read_obj_vertices(test::ict_kit() / "identities/actor.obj"));
    target_ = std::make_unique<PolygonMesh>(read_obj(test::ict_kit() / "identities/target_a.obj"));
    maps_ = std::make_unique<std::vector<LinearMap>>(baseline_maps(*target_, *layout_));
    maps_->push_back(
        {"nothing", Eigen::MatrixXd::Zero(target_->V.rows(),
                                          static_cast<Eigen::Index>(layout_->markers.size()))});
    take_ =
        std::make_unique<Take>(read_live_link_csv(test::data_path("takes/arkit/alex_rom_3.csv")));
  }
  static void TearDownTestSuite() {
    model_.reset();
    layout_.reset();
    actor_.reset();
    target_.reset();
    maps_.reset();
    take_.reset();
  }

  static void print(const std::vector<Accuracy>& results) {
    for (const Accuracy& a : results) std::cout << a.to_json() << "\n";
  }
  static const Accuracy& find(const std::vector<Accuracy>& results, const std::string& method) {
    return *std::find_if(results.begin(), results.end(),
                         [&](const Accuracy& a) { return a.method == method; });
  }

  static std::unique_ptr<FaceModel> model_;
  static std::unique_ptr<MarkerLayout> layout_;
  static std::unique_ptr<Vertices> actor_;
  static std::unique_ptr<PolygonMesh> target_;
  static std::unique_ptr<std::vector<LinearMap>> maps_;
  static std::unique_ptr<Take> take_;
};

std::unique_ptr<FaceModel> Evaluation::model_;
std::unique_ptr<MarkerLayout> Evaluation::layout_;
std::unique_ptr<Vertices> Evaluation::actor_;
std::unique_ptr<PolygonMesh> Evaluation::target_;
std::unique_ptr<std::vector<LinearMap>> Evaluation::maps_;
std::unique_ptr<Take> Evaluation::take_;

TEST_F(Evaluation, IctSkinOuterBoundaryIsTheNeck) {
  const Triangles F = skin_triangles(*target_, kLastSkinVertex);
  const auto loops = boundary_loops(F);
  ASSERT_EQ(loops.size(), 4u);  // two eyes, the mouth (74 vertices), the neck (54)
  const std::vector<int> neck = outer_boundary(F, target_->V);
  EXPECT_EQ(neck.size(), 54u);
  const auto mean_height = [&](const std::vector<int>& loop) {
    double y = 0.0;
    for (const int v : loop) y += target_->V(v, 1);
    return y / static_cast<double>(loop.size());
  };
  for (const auto& loop : loops) {
    if (loop != neck) {
      EXPECT_GT(mean_height(loop), mean_height(neck) + 10.0);
    }
  }
}

TEST_F(Evaluation, BaselinesMoveMarkerVerticesWithTheirMarkers) {
  const Triangles F = skin_triangles(*target_, kLastSkinVertex);
  const std::vector<int> neck = outer_boundary(F, target_->V);
  for (const LinearMap& map : *maps_) {
    if (map.method == "nothing") continue;
    ASSERT_EQ(map.W.rows(), target_->V.rows()) << map.method;
    ASSERT_EQ(map.W.cols(), static_cast<Eigen::Index>(layout_->markers.size())) << map.method;
    for (std::size_t k = 0; k < layout_->markers.size(); ++k) {
      Eigen::RowVectorXd unit = Eigen::RowVectorXd::Zero(map.W.cols());
      unit(static_cast<Eigen::Index>(k)) = 1.0;
      EXPECT_EQ(map.W.row(layout_->markers[k].vertex), unit) << map.method << " marker " << k;
    }
  }
  const Eigen::MatrixXd& biharmonic = maps_->at(2).W;
  ASSERT_EQ(maps_->at(2).method, "biharmonic");
  for (const int v : neck) EXPECT_TRUE(biharmonic.row(v).isZero(0.0)) << v;
  EXPECT_TRUE(biharmonic.bottomRows(biharmonic.rows() - kLastSkinVertex - 1).isZero(0.0));
}

TEST_F(Evaluation, BaselinesOnTheFirst300FramesOfAlexRom3) {
  EvaluationOptions options;
  options.frame_count = 300;
  const std::vector<Accuracy> results =
      evaluate_linear_maps(*model_, *layout_, *actor_, target_->V, *take_, *maps_, options);
  print(results);
  ASSERT_EQ(results.size(), 4u);
  for (const Accuracy& a : results) {
    EXPECT_GT(a.frames, 250u) << a.method;
    EXPECT_LE(a.frames, 300u) << a.method;
    if (a.method == "nothing") continue;
    EXPECT_GT(a.rel_rms_narrow, 0.0) << a.method;
    EXPECT_LT(a.rel_rms_narrow, 1.2) << a.method;
  }
  EXPECT_LT(find(results, "rbf").rel_rms_narrow, 1.0);
  EXPECT_DOUBLE_EQ(find(results, "nothing").rel_rms_narrow, 1.0);
  EXPECT_DOUBLE_EQ(find(results, "nothing").rel_rms_skin, 1.0);
}

// The whole take and 200 random four-expression frames are commands, not tests:
// scripts/eval.sh target_a random (facerelay-rig eval on the same frames, same figures).

}  // namespace
}  // namespace facerelay
