#include "server/core_remap_stage.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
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

TEST(Sha256, TheStandardsTestVectors) {
  const auto hex = [](const SharedRigs::Digest& d) {
    std::string out;
    for (const std::uint8_t byte : d) {
      out += "0123456789abcdef"[byte >> 4];
      out += "0123456789abcdef"[byte & 15];
    }
    return out;
  };
  // FIPS 180-2, appendix B.1 and B.2 (coreutils' sha256sum prints the same).
  EXPECT_EQ(hex(sha256("abc")), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(hex(sha256("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq")),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

// The same rig file at two paths (a character registered for two actors) is read and
// compiled once; each stage keeps its own calibration, and gives the frames of a stage
// with a rig of its own. Another file is another rig; a rig no stage uses is let go.
TEST_F(CoreRemapStage, StagesOfTheSameBytesShareTheRigAndKeepTheirOwnCalibration) {
  fs::copy_file(*dir_ / "target_a.rig", *dir_ / "copy.rig", fs::copy_options::overwrite_existing);
  Rig renamed = *rig_;
  renamed.name = "another";
  write_rig(*dir_ / "another.rig", renamed);

  SharedRigs rigs;
  auto first = load_core_remap_stage(*dir_ / "target_a.rig", rigs);
  auto second = load_core_remap_stage(*dir_ / "copy.rig", rigs);
  EXPECT_EQ(rigs.size(), 1u);
  EXPECT_EQ(rigs.reused(), 1u);
  EXPECT_EQ(first->rest_positions().data(), second->rest_positions().data());  // one copy
  auto third = load_core_remap_stage(*dir_ / "another.rig", rigs);
  EXPECT_EQ(rigs.size(), 2u);
  EXPECT_NE(third->rest_positions().data(), first->rest_positions().data());

  const std::vector<std::uint8_t> valid(39, 1);
  std::vector<float> wider = *neutral_;  // another actor: not the first one moved
  for (float& x : wider) x *= 1.05f;
  first->calibrate(*neutral_, valid);
  second->calibrate(wider, valid);
  std::vector<float> frame = *neutral_;
  for (const char* n : {"CHIN_C", "MENTOLAB", "LL_C", "LL_L", "LL_R"}) {
    frame[3 * static_cast<std::size_t>(layout_->marker_index(n)) + 1] -= 1.0f;
  }
  std::vector<float> a(3 * 26719), b(3 * 26719), alone_a(3 * 26719), alone_b(3 * 26719);
  first->apply(frame, valid, a);
  second->apply(frame, valid, b);
  const auto alone_first = load_core_remap_stage(*dir_ / "target_a.rig");
  const auto alone_second = load_core_remap_stage(*dir_ / "copy.rig");
  alone_first->calibrate(*neutral_, valid);
  alone_second->calibrate(wider, valid);
  alone_first->apply(frame, valid, alone_a);
  alone_second->apply(frame, valid, alone_b);
  EXPECT_EQ(a, alone_a);
  EXPECT_EQ(b, alone_b);
  EXPECT_NE(a, b);

  first.reset();
  second.reset();
  EXPECT_EQ(rigs.size(), 1u);  // only another.rig is in use
  auto again = load_core_remap_stage(*dir_ / "copy.rig", rigs);
  EXPECT_EQ(rigs.reused(), 1u);  // read again: nothing held it
  EXPECT_EQ(rigs.size(), 2u);
}

}  // namespace
}  // namespace facerelay::server
