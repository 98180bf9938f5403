#include "core/head_stabilization.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "allocation_counter.h"
#include "core/errors.h"
#include "core/marker_layout.h"
#include "core/trc.h"
#include "test_data.h"

namespace facerelay {
namespace {

// Points spread like head markers: a few centimetres around a centre far from the origin.
std::vector<Eigen::Vector3d> random_points(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(-8.0, 8.0);
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < n; ++i) p.emplace_back(20.0 + u(rng), 150.0 + u(rng), 5.0 + u(rng));
  return p;
}

RigidTransform random_transform(std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  RigidTransform T;
  T.R = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
  T.t = Eigen::Vector3d(g(rng), g(rng), g(rng)) * 30.0;
  return T;
}

std::vector<Eigen::Vector3d> transformed(const RigidTransform& T,
                                         const std::vector<Eigen::Vector3d>& p) {
  std::vector<Eigen::Vector3d> q;
  for (const auto& x : p) q.push_back(T.apply(x));
  return q;
}

TEST(RigidFit, RecoversKnownMotionExactly) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const auto source = random_points(rng, 6);
    const RigidTransform truth = random_transform(rng);
    const auto fit = rigid_fit(source, transformed(truth, source));
    ASSERT_TRUE(fit.has_value());
    EXPECT_LT((fit->R - truth.R).norm(), 1e-12) << "trial " << trial;
    EXPECT_LT((fit->t - truth.t).norm(), 1e-12 * 200.0) << "trial " << trial;  // |t| ~ 1e2
    EXPECT_NEAR(fit->R.determinant(), 1.0, 1e-12);
  }
}

TEST(RigidFit, ThreePointsAreEnough) {
  std::mt19937 rng(11);
  const auto source = random_points(rng, 3);
  const RigidTransform truth = random_transform(rng);
  const auto fit = rigid_fit(source, transformed(truth, source));
  ASSERT_TRUE(fit.has_value());
  EXPECT_LT((fit->R - truth.R).norm(), 1e-12);
}

TEST(RigidFit, IgnoresInvalidAndNonFinitePoints) {
  std::mt19937 rng(3);
  const auto source = random_points(rng, 6);
  const RigidTransform truth = random_transform(rng);
  auto target = transformed(truth, source);
  target[2] += Eigen::Vector3d(50.0, -40.0, 10.0);           // a flipped marker, flagged invalid
  target[4].x() = std::numeric_limits<double>::quiet_NaN();  // a NaN, flagged valid
  const std::vector<double> weights{1, 1, 0, 1, 1, 1};
  const auto fit = rigid_fit(source, target, weights);
  ASSERT_TRUE(fit.has_value());
  EXPECT_LT((fit->R - truth.R).norm(), 1e-12);
  EXPECT_LT((fit->t - truth.t).norm(), 1e-10);
  // Without the weight the outlier pulls the fit away: the test can fail.
  const auto unweighted = rigid_fit(source, target);
  ASSERT_TRUE(unweighted.has_value());
  EXPECT_GT((unweighted->R - truth.R).norm(), 1e-3);
}

TEST(RigidFit, NoiseGivesSmallError) {
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 0.05);  // 0.5 mm on markers in cm
  double worst_angle = 0.0;
  for (int trial = 0; trial < 50; ++trial) {
    const auto source = random_points(rng, 6);
    const RigidTransform truth = random_transform(rng);
    auto target = transformed(truth, source);
    for (auto& p : target) p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    const auto fit = rigid_fit(source, target);
    ASSERT_TRUE(fit.has_value());
    const double angle = Eigen::AngleAxisd(fit->R * truth.R.transpose()).angle();
    worst_angle = std::max(worst_angle, angle);
    // Position error at the points' centre: about noise / sqrt(N).
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (const auto& p : source) centre += p / 6.0;
    EXPECT_LT((fit->apply(centre) - truth.apply(centre)).norm(), 0.15);
  }
  // Noise 0.05 over a lever of ~8 gives ~0.006 rad; allow a generous 3.5x.
  EXPECT_LT(worst_angle, 0.02);
}

TEST(RigidFit, ReflectionGivesProperRotation) {
  std::mt19937 rng(9);
  const auto source = random_points(rng, 8);
  std::vector<Eigen::Vector3d> mirrored;
  for (const auto& p : source) mirrored.emplace_back(-p.x(), p.y(), p.z());
  const auto fit = rigid_fit(source, mirrored);
  ASSERT_TRUE(fit.has_value());
  EXPECT_NEAR(fit->R.determinant(), 1.0, 1e-12);
  EXPECT_LT((fit->R.transpose() * fit->R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  // It is the best rotation: no better than the mirror, but better than the identity.
  double residual = 0.0;
  double identity_residual = 0.0;
  Eigen::Vector3d ms = Eigen::Vector3d::Zero(), md = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < source.size(); ++i) ms += source[i], md += mirrored[i];
  ms /= source.size(), md /= source.size();
  for (std::size_t i = 0; i < source.size(); ++i) {
    residual += (fit->apply(source[i]) - mirrored[i]).squaredNorm();
    identity_residual += (source[i] - ms + md - mirrored[i]).squaredNorm();
  }
  EXPECT_GT(residual, 1e-3);
  EXPECT_LE(residual, identity_residual + 1e-9);
}

TEST(RigidFit, CollinearOrTooFewPointsGiveNoResult) {
  std::vector<Eigen::Vector3d> line;
  for (int i = 0; i < 5; ++i) line.emplace_back(1.0 + i, 2.0 + 2.0 * i, -1.0 + 0.5 * i);
  EXPECT_FALSE(rigid_fit(line, line).has_value());

  std::mt19937 rng(1);
  const auto source = random_points(rng, 4);
  const std::vector<double> two_valid{1, 0, 1, 0};
  EXPECT_FALSE(rigid_fit(source, source, two_valid).has_value());
  EXPECT_FALSE(rigid_fit(std::span<const Eigen::Vector3d>(source.data(), 2),
                         std::span<const Eigen::Vector3d>(source.data(), 2))
                   .has_value());
  std::vector<Eigen::Vector3d> same(4, Eigen::Vector3d(1, 2, 3));
  EXPECT_FALSE(rigid_fit(same, same).has_value());
}

TEST(RigidFit, RejectsBrokenInput) {
  std::vector<Eigen::Vector3d> a(4, Eigen::Vector3d::Zero()), b(3, Eigen::Vector3d::Zero());
  EXPECT_THROW(rigid_fit(a, b), InvalidInputError);
  const std::vector<double> negative{1, 1, -1, 1};
  EXPECT_THROW(rigid_fit(a, a, negative), InvalidInputError);
  const std::vector<double> short_weights{1, 1};
  EXPECT_THROW(rigid_fit(a, a, short_weights), InvalidInputError);
}

class HeadStabilizerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::mt19937 rng(21);
    neutral_ = random_points(rng, 10);
    truth_ = random_transform(rng);
    frame_ = transformed(truth_, neutral_);
    // Face markers (not rigid) move on top of the head motion.
    for (int m = 5; m < 10; ++m) {
      face_motion_.emplace_back(0.1 * m, -0.3, 0.2);
      frame_[m] = truth_.apply(neutral_[m] + face_motion_.back());
    }
  }
  std::vector<Eigen::Vector3d> neutral_, frame_, face_motion_;
  RigidTransform truth_;
  const std::vector<int> rigid_{0, 1, 2, 3, 4};
};

TEST_F(HeadStabilizerTest, FitsPoseAndExpressesFaceMotionInHeadFrame) {
  HeadStabilizer stabilizer(neutral_, rigid_);
  const RigidTransform& pose = stabilizer.stabilize(frame_);
  EXPECT_TRUE(stabilizer.last_fit_succeeded());
  EXPECT_LT((pose.R - truth_.R).norm(), 1e-12);
  std::vector<Eigen::Vector3d> head(frame_.size());
  stabilizer.to_head_frame(frame_, head);
  for (int m = 0; m < 10; ++m) {
    const Eigen::Vector3d motion = head[m] - neutral_[m];
    const Eigen::Vector3d expected = m < 5 ? Eigen::Vector3d::Zero() : face_motion_[m - 5];
    EXPECT_LT((motion - expected).norm(), 1e-10) << "marker " << m;
  }
}

TEST_F(HeadStabilizerTest, OneRigidMarkerInvalid) {
  HeadStabilizer stabilizer(neutral_, rigid_);
  std::vector<std::uint8_t> validity(10, 1);
  validity[1] = 0;
  frame_[1] = Eigen::Vector3d(1e3, 0, 0);
  const RigidTransform& pose = stabilizer.stabilize(frame_, validity);
  EXPECT_TRUE(stabilizer.last_fit_succeeded());
  EXPECT_LT((pose.R - truth_.R).norm(), 1e-12);
  EXPECT_LT((pose.t - truth_.t).norm(), 1e-10);
}

TEST_F(HeadStabilizerTest, HoldsLastPoseWhenFrameCannotBeFitted) {
  HeadStabilizer stabilizer(neutral_, rigid_);
  stabilizer.stabilize(frame_);
  std::vector<std::uint8_t> validity(10, 1);
  validity[0] = validity[2] = validity[3] = 0;  // two rigid markers left
  const RigidTransform held = stabilizer.stabilize(neutral_, validity);
  EXPECT_FALSE(stabilizer.last_fit_succeeded());
  EXPECT_EQ(stabilizer.failed_fit_count(), 1u);
  EXPECT_LT((held.R - truth_.R).norm(), 1e-12);
  EXPECT_THROW(stabilizer.stabilize(std::span<const Eigen::Vector3d>(neutral_.data(), 9)),
               InvalidInputError);
}

TEST_F(HeadStabilizerTest, NoAllocationPerFrame) {
  HeadStabilizer stabilizer(neutral_, rigid_);
  std::vector<Eigen::Vector3d> head(frame_.size());
  std::vector<std::uint8_t> validity(10, 1);
  validity[4] = 0;
  test::AllocationCounter counter;
  for (int i = 0; i < 3; ++i) {
    stabilizer.stabilize(frame_, validity);
    stabilizer.to_head_frame(frame_, head);
  }
  EXPECT_EQ(counter.count(), 0u);
}

TEST_F(HeadStabilizerTest, RejectsBadConstruction) {
  const std::vector<int> out_of_range{0, 1, 10};
  EXPECT_THROW(HeadStabilizer(neutral_, out_of_range), InvalidInputError);
  const std::vector<int> repeated{0, 1, 1, 2};
  EXPECT_THROW(HeadStabilizer(neutral_, repeated), InvalidInputError);
  const std::vector<int> two{0, 1};
  EXPECT_THROW(HeadStabilizer(neutral_, two), InvalidInputError);
}

// A real optical take with head motion (AnimFace jaw, 41 markers, 1,590 frames, cm),
// stabilized on the layout's four rigid markers, frame 0 as the neutral.
TEST(HeadStabilizer, OpticalTakeWithHeadMotion) {
  const Take take = read_trc(test::data_path("takes/optical/animface_jaw.trc"));
  const MarkerLayout layout = read_marker_layout(test::ict_kit() / "markers/animface41.json");
  std::vector<int> rigid;
  for (const auto& name : layout.rigid) rigid.push_back(take.marker_index(name));
  ASSERT_EQ(rigid.size(), 4u);
  const std::size_t M = take.marker_count();
  const std::vector<Eigen::Vector3d> neutral(take.positions.begin(),
                                             take.positions.begin() + static_cast<long>(M));
  HeadStabilizer stabilizer(neutral, rigid);
  std::vector<Eigen::Vector3d> head(M);
  std::vector<double> residuals;
  double max_angle = 0.0, world_motion = 0.0, head_motion = 0.0;
  for (std::size_t f = 0; f < take.frame_count(); ++f) {
    const std::span<const Eigen::Vector3d> x(take.positions.data() + f * M, M);
    const std::span<const std::uint8_t> valid(take.valid.data() + f * M, M);
    const RigidTransform& pose = stabilizer.stabilize(x, valid);
    ASSERT_TRUE(stabilizer.last_fit_succeeded()) << "frame " << f;
    max_angle = std::max(max_angle, Eigen::AngleAxisd(pose.R).angle());
    stabilizer.to_head_frame(x, head);
    double sum = 0.0;
    for (const int m : rigid) {
      sum += (pose.apply(neutral[m]) - x[m]).squaredNorm();
      world_motion += (x[m] - neutral[m]).norm();
      head_motion += (head[m] - neutral[m]).norm();
    }
    residuals.push_back(std::sqrt(sum / 4.0));
  }
  std::sort(residuals.begin(), residuals.end());
  const double p95 = residuals[residuals.size() * 95 / 100];
  // Measured: the head turns up to 4.5°; the rigid markers' RMS residual is 0.27 mm at
  // the median and 0.45 mm at the 95th percentile (forehead skin slides a little).
  EXPECT_GT(max_angle, 2.0 * std::numbers::pi / 180.0);
  EXPECT_LT(p95, 0.1);  // cm
  // In the head frame the rigid markers barely move; in the world frame they do.
  EXPECT_LT(head_motion, 0.2 * world_motion);
}

}  // namespace
}  // namespace facerelay
