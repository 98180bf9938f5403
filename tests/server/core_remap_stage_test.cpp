#include "server/core_remap_stage.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <vector>

#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/remapper.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "core/rig_file.h"
#include "test_data.h"

namespace facerelay::server {
namespace {

namespace fs = std::filesystem;

/// The ICT target_a rig written to a rig file once for the suite.
class CoreRemapStage : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const PolygonMesh target = read_obj(test::ict_kit() / "identities/target_a.obj");
    layout_ = new MarkerLayout(read_marker_layout(test::ict_kit() / "markers/ict39.json"));
    const BuildResult build = build_weights(target, *layout_, ict_rig_build_options());
    rig_ = new Rig(make_rig(target, *layout_, build, "target_a"));
    dir_ = new fs::path(fs::temp_directory_path() /
                        ("facerelay_core_remap_stage_test_" + std::to_string(::getpid())));
    fs::create_directories(*dir_);
    write_rig(*dir_ / "target_a.rig", *rig_);
    const Vertices actor = read_obj_vertices(test::ict_kit() / "identities/actor.obj");
    neutral_ = new std::vector<float>;
    for (const auto& m : layout_->markers) {
      for (int c = 0; c < 3; ++c) neutral_->push_back(static_cast<float>(actor(m.vertex, c)));
    }
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete rig_;
    delete layout_;
    delete neutral_;
  }

  static MarkerLayout* layout_;
  static Rig* rig_;
  static fs::path* dir_;
  static std::vector<float>* neutral_;
};
MarkerLayout* CoreRemapStage::layout_ = nullptr;
Rig* CoreRemapStage::rig_ = nullptr;
fs::path* CoreRemapStage::dir_ = nullptr;
std::vector<float>* CoreRemapStage::neutral_ = nullptr;

TEST_F(CoreRemapStage, LoadsTheRigFileAndDescribesIt) {
  const auto stage = load_core_remap_stage(*dir_ / "target_a.rig");
  EXPECT_EQ(stage->vertex_count(), 26719u);
  ASSERT_EQ(stage->marker_names().size(), 39u);
  EXPECT_EQ(stage->marker_names()[0], layout_->markers[0].name);
  ASSERT_EQ(stage->rest_positions().size(), 3u * 26719u);
  EXPECT_EQ(stage->rest_positions()[5], rig_->rest[5]);
}

TEST_F(CoreRemapStage, AppliesFramesAsCoresRemapperDoes) {
  const auto stage = load_core_remap_stage(*dir_ / "target_a.rig");
  const std::vector<std::uint8_t> valid(39, 1);
  std::vector<float> out(3 * 26719);
  EXPECT_THROW(stage->apply(*neutral_, valid, out), std::logic_error);  // not calibrated

  stage->calibrate(*neutral_, valid);
  stage->apply(*neutral_, valid, out);
  EXPECT_EQ(out, rig_->rest);  // the neutral frame is the rest pose

  // A frame with the jaw markers moved down: the same bytes as core's Remapper.
  std::vector<float> frame = *neutral_;
  for (const char* n : {"CHIN_C", "MENTOLAB", "LL_C", "LL_L", "LL_R"}) {
    frame[3 * static_cast<std::size_t>(layout_->marker_index(n)) + 1] -= 1.0f;
  }
  const FrameOutput r = stage->apply(frame, valid, out);
  EXPECT_EQ(r.filled_marker_count, 0u);
  EXPECT_FLOAT_EQ(r.head_pose.rotation[0], 1.0f);

  Remapper reference(std::make_shared<const Rig>(*rig_));
  std::vector<Eigen::Vector3d> neutral;
  for (std::size_t k = 0; k < 39; ++k) {
    neutral.emplace_back((*neutral_)[3 * k], (*neutral_)[3 * k + 1], (*neutral_)[3 * k + 2]);
  }
  reference.calibrate(neutral, valid);
  std::vector<float> expected(out.size());
  reference.apply(std::span<const float>(frame), valid, expected);
  EXPECT_EQ(out, expected);
  EXPECT_NE(out, rig_->rest);
}

TEST_F(CoreRemapStage, WrongMarkerCountIsRejected) {
  const auto stage = load_core_remap_stage(*dir_ / "target_a.rig");
  const std::vector<float> short_frame(3 * 38, 0.0f);
  const std::vector<std::uint8_t> valid(38, 1);
  EXPECT_THROW(stage->calibrate(short_frame, valid), std::invalid_argument);
}

TEST_F(CoreRemapStage, AMissingRigFileNamesThePath) {
  try {
    load_core_remap_stage(*dir_ / "missing.rig");
    FAIL() << "expected an exception";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("missing.rig"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace facerelay::server
