#include "core/remapper.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <stdexcept>
#include <vector>

#include "allocation_counter.h"
#include "core/errors.h"
#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/rig_builder.h"
#include "test_data.h"

namespace facerelay {
namespace {

using Markers = std::vector<Eigen::Vector3d>;

/// The ICT model, ict39, the actor and target_a loaded once; the rig built from target_a
/// once (its BuildResult kept for the uncompiled reference).
class RemapperTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_ = std::make_unique<FaceModel>(test::ict_kit());
    layout_ =
        std::make_unique<MarkerLayout>(read_marker_layout(test::ict_kit() / "markers/ict39.json"));
    actor_ =
        std::make_unique<Vertices>(read_obj_vertices(test::ict_kit() / "identities/actor.obj"));
    target_ = std::make_unique<PolygonMesh>(read_obj(test::ict_kit() / "identities/target_a.obj"));
    build_ = std::make_unique<BuildResult>(build_weights(*target_, *layout_, ict_rig_build_options()));
    rig_ = std::make_shared<const Rig>(make_rig(*target_, *layout_, *build_, "target_a"));
    for (const LayoutMarker& m : layout_->markers) {
      vertices_.push_back(m.vertex);
      neutral_.push_back(actor_->row(m.vertex).transpose());
    }
  }
  static void TearDownTestSuite() {
    model_.reset();
    layout_.reset();
    actor_.reset();
    target_.reset();
    build_.reset();
    rig_.reset();
  }

  static std::vector<float> output() { return std::vector<float>(rig_->rest.size()); }
  static RigidTransform random_pose(std::mt19937& rng) {
    std::normal_distribution<double> normal(0.0, 1.0);
    const Eigen::Vector3d axis = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    RigidTransform pose;
    pose.R = Eigen::AngleAxisd(0.6 * normal(rng), axis).toRotationMatrix();
    pose.t = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)) * 5.0;
    return pose;
  }
  static Markers moved(const Markers& markers, const RigidTransform& pose) {
    Markers out;
    for (const Eigen::Vector3d& x : markers) out.push_back(pose.apply(x));
    return out;
  }
  static double max_difference(std::span<const float> a, std::span<const float> b) {
    double d = 0.0;
    for (std::size_t i = 0; i < a.size(); ++i) d = std::max(d, std::abs(double(a[i]) - double(b[i])));
    return d;
  }

  static inline std::unique_ptr<FaceModel> model_;
  static inline std::unique_ptr<MarkerLayout> layout_;
  static inline std::unique_ptr<Vertices> actor_;
  static inline std::unique_ptr<PolygonMesh> target_;
  static inline std::unique_ptr<BuildResult> build_;
  static inline std::shared_ptr<const Rig> rig_;
  static inline std::vector<int> vertices_;
  static inline Markers neutral_;
};

TEST_F(RemapperTest, ApplyBeforeCalibrateThrows) {
  Remapper remapper(rig_);
  std::vector<float> out = output();
  EXPECT_FALSE(remapper.is_calibrated());
  EXPECT_THROW(remapper.apply(std::span<const Eigen::Vector3d>(neutral_), {}, out), std::logic_error);
}

}  // namespace
}  // namespace facerelay
