#include "core/evaluation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <random>
#include <set>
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

// The figures on whole takes, for the report: slow (about 80 s), so run only when asked,
// FACERELAY_FULL_EVALUATION=1 evaluation_test --gtest_filter='*Full*'.
// Measured (rel_rms_narrow, lip_gap_p95_mm): alex_rom_3, 4,030 frames: nearest marker
// 0.564, 5.3; RBF 0.475, 31.8; biharmonic 0.371, 2.5. 200 random frames: nearest marker
// 0.490, RBF 0.404, biharmonic 0.282.
TEST_F(Evaluation, FullAlexRom3AndRandomFourExpressionFrames) {
  if (std::getenv("FACERELAY_FULL_EVALUATION") == nullptr)
    GTEST_SKIP() << "set FACERELAY_FULL_EVALUATION=1 to run";
  std::cout << "alex_rom_3, actor -> target_a, all frames:\n";
  print(evaluate_linear_maps(*model_, *layout_, *actor_, target_->V, *take_, *maps_));

  // 200 frames, each four random ARKit channels at uniform random weights.
  Take random;
  random.rate_hz = 30.0;
  std::set<std::string> seen;
  for (const auto& d : arkit_to_ict()) {
    if (seen.insert(d.arkit).second) random.channel_names.push_back(d.arkit);
  }
  constexpr std::size_t kFrames = 200;
  std::mt19937 rng(2009);
  std::uniform_real_distribution<double> weight(0.0, 1.0);
  std::vector<std::size_t> channel(random.channel_count());
  for (std::size_t c = 0; c < channel.size(); ++c) channel[c] = c;
  random.channels.assign(kFrames * random.channel_count(), 0.0);
  for (std::size_t f = 0; f < kFrames; ++f) {
    random.timestamps_s.push_back(static_cast<double>(f) / 30.0);
    std::shuffle(channel.begin(), channel.end(), rng);
    for (std::size_t i = 0; i < 4; ++i)
      random.channels[f * random.channel_count() + channel[i]] = weight(rng);
  }
  random.timecodes.assign(kFrames, std::nullopt);
  random.frame_valid.assign(kFrames, 1);
  std::cout << "200 random four-expression frames, actor -> target_a:\n";
  print(evaluate_linear_maps(*model_, *layout_, *actor_, target_->V, random, *maps_));
}

}  // namespace
}  // namespace facerelay
