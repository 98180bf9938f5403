#include "core/curve_drive.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "core/errors.h"

namespace facerelay {
namespace {

/// Two vertices, shapes with distinct deltas per example.
struct Fixture {
  std::vector<float> rest = {1.0f, 2.0f, 3.0f, -1.0f, 0.5f, 4.0f};
  ExampleShapes shapes;
  Fixture(std::vector<std::string> names) {
    shapes.names = std::move(names);
    shapes.deltas.resize(6, static_cast<Eigen::Index>(shapes.names.size()));
    for (Eigen::Index e = 0; e < shapes.deltas.cols(); ++e) {
      for (Eigen::Index i = 0; i < 6; ++i) {
        shapes.deltas(i, e) = static_cast<float>((e + 1) * 10 + i);
      }
    }
  }
};

TEST(CurveDrive, NamesMapAsArkitToIct) {
  EXPECT_EQ(arkit_curve_of("eyeBlink_L"), "EyeBlinkLeft");
  EXPECT_EQ(arkit_curve_of("jawOpen"), "JawOpen");
  EXPECT_EQ(arkit_curve_of("jawLeft"), "JawLeft");
  // BrowInnerUp and CheekPuff drive both sides of the kit, and ARKit's unsided shape.
  EXPECT_EQ(arkit_curve_of("browInnerUp_L"), "BrowInnerUp");
  EXPECT_EQ(arkit_curve_of("browInnerUp_R"), "BrowInnerUp");
  EXPECT_EQ(arkit_curve_of("browInnerUp"), "BrowInnerUp");
  EXPECT_EQ(arkit_curve_of("cheekPuff_L"), "CheekPuff");
  EXPECT_EQ(arkit_curve_of("cheekPuff_R"), "CheekPuff");
  EXPECT_EQ(arkit_curve_of("tongueOut"), "TongueOut");
  EXPECT_FALSE(arkit_curve_of("headYaw").has_value());
  EXPECT_FALSE(arkit_curve_of("JawOpen").has_value());  // exact: ARKit's shape names
  EXPECT_FALSE(arkit_curve_of("smile").has_value());
  Fixture f({"jawOpen", "cheekPuff_L", "cheekPuff_R", "smile"});
  EXPECT_EQ(arkit_example_count(f.shapes), 3u);
}

TEST(CurveDrive, OneExampleAtWeightOneIsRestPlusItsDelta) {
  Fixture f({"jawOpen", "eyeBlink_L", "smile"});
  const std::vector<std::string> curves = {"EyeBlinkLeft", "JawOpen", "TongueOut"};
  const CurveDrive drive(f.rest, f.shapes, curves);
  EXPECT_EQ(drive.driven_example_count(), 2u);  // "smile" is driven by nothing
  Eigen::VectorXf weights;
  std::vector<float> out(6);
  ASSERT_TRUE(drive.frame(std::vector<float>{0.0f, 1.0f, 0.7f}, weights, out));
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_FLOAT_EQ(out[i], f.rest[i] + f.shapes.deltas(static_cast<Eigen::Index>(i), 0)) << i;
  }
  // Weights add linearly.
  ASSERT_TRUE(drive.frame(std::vector<float>{0.5f, 0.25f, 0.0f}, weights, out));
  for (std::size_t i = 0; i < 6; ++i) {
    const auto r = static_cast<Eigen::Index>(i);
    EXPECT_FLOAT_EQ(out[i],
                    f.rest[i] + 0.25f * f.shapes.deltas(r, 0) + 0.5f * f.shapes.deltas(r, 1));
  }
  // All curves at 0: the rest.
  ASSERT_TRUE(drive.frame(std::vector<float>{0.0f, 0.0f, 0.0f}, weights, out));
  for (std::size_t i = 0; i < 6; ++i) EXPECT_EQ(out[i], f.rest[i]);
}

TEST(CurveDrive, OneCurveDrivesBothSides) {
  Fixture f({"browInnerUp_L", "browInnerUp_R"});
  const CurveDrive drive(f.rest, f.shapes, {"BrowInnerUp"});
  EXPECT_EQ(drive.driven_example_count(), 2u);
  Eigen::VectorXf weights;
  std::vector<float> out(6);
  ASSERT_TRUE(drive.frame(std::vector<float>{0.5f}, weights, out));
  for (std::size_t i = 0; i < 6; ++i) {
    const auto r = static_cast<Eigen::Index>(i);
    EXPECT_FLOAT_EQ(out[i], f.rest[i] + 0.5f * (f.shapes.deltas(r, 0) + f.shapes.deltas(r, 1)));
  }
}

TEST(CurveDrive, NonFiniteDrivingCurveIsALostFrame) {
  Fixture f({"jawOpen"});
  const CurveDrive drive(f.rest, f.shapes, {"JawOpen", "HeadYaw"});
  Eigen::VectorXf weights;
  std::vector<float> out(6);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  EXPECT_FALSE(drive.frame(std::vector<float>{nan, 0.0f}, weights, out));
  EXPECT_TRUE(drive.frame(std::vector<float>{0.0f, nan}, weights, out));  // drives no shape
}

TEST(CurveDrive, RefusesWhatDoesNotFit) {
  Fixture f({"smile"});
  EXPECT_THROW(CurveDrive(f.rest, f.shapes, {"JawOpen"}), InvalidInputError);  // none driven
  Fixture g({"jawOpen"});
  EXPECT_THROW(CurveDrive(std::vector<float>(9, 0.0f), g.shapes, {"JawOpen"}), InvalidInputError);
  const CurveDrive drive(g.rest, g.shapes, {"JawOpen"});
  Eigen::VectorXf weights;
  std::vector<float> out(6), short_out(3);
  EXPECT_THROW(drive.frame(std::vector<float>{0.0f, 1.0f}, weights, out), InvalidInputError);
  EXPECT_THROW(drive.frame(std::vector<float>{1.0f}, weights, short_out), InvalidInputError);
}

TEST(CurveDrive, HeadPoseTurnsAboutTheRestsCentre) {
  Fixture f({"jawOpen"});
  const CurveDrive drive(f.rest, f.shapes, {"JawOpen", "HeadYaw", "HeadPitch", "HeadRoll"});
  const Eigen::Vector3d centre(0.0, 1.25, 3.5);  // of the bounding box of the two vertices
  const Eigen::Isometry3d pose = drive.head_pose(std::vector<float>{0.0f, 0.3f, -0.2f, 0.1f});
  EXPECT_LT((pose * centre - centre).norm(), 1e-12);
  EXPECT_GT((pose.linear() - Eigen::Matrix3d::Identity()).norm(), 0.1);
  const CurveDrive no_head(f.rest, f.shapes, {"JawOpen"});
  EXPECT_TRUE(no_head.head_pose(std::vector<float>{0.0f}).isApprox(Eigen::Isometry3d::Identity()));
}

}  // namespace
}  // namespace facerelay
