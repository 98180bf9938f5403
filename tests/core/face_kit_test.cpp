#include "core/face_kit.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <numbers>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <unistd.h>

#include "core/c3d.h"
#include "core/errors.h"
#include "core/face_model.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/trc.h"
#include "test_data.h"

namespace facerelay {
namespace {

// The float deltas keep positions to well under 1e-5 cm.
constexpr double kTolerance = 1e-5;

/// A Live Link take of `frames` frames at 30 Hz, every ARKit channel and head angle zero.
Take live_link_take(std::size_t frames) {
  Take take;
  take.rate_hz = 30.0;
  std::set<std::string> seen;
  for (const auto& d : arkit_to_ict()) {
    if (seen.insert(d.arkit).second) take.channel_names.push_back(d.arkit);
  }
  for (const char* extra : {"TongueOut", "HeadYaw", "HeadPitch", "HeadRoll"}) {
    take.channel_names.emplace_back(extra);
  }
  for (std::size_t f = 0; f < frames; ++f)
    take.timestamps_s.push_back(static_cast<double>(f) / 30.0);
  take.timecodes.assign(frames, std::nullopt);
  take.frame_valid.assign(frames, 1);
  take.channels.assign(frames * take.channel_count(), 0.0);
  return take;
}

void set_channel(Take& take, std::size_t frame, const std::string& name, double value) {
  const int c = take.channel_index(name);
  ASSERT_GE(c, 0) << name;
  take.channels[frame * take.channel_count() + static_cast<std::size_t>(c)] = value;
}

/// A take whose weights wander smoothly over several expressions.
Take wandering_take(std::size_t frames) {
  Take take = live_link_take(frames);
  for (std::size_t f = 0; f < frames; ++f) {
    const double t = static_cast<double>(f) / 30.0;
    set_channel(take, f, "JawOpen", 0.5 + 0.5 * std::sin(1.3 * t));
    set_channel(take, f, "MouthSmileLeft", 0.5 + 0.5 * std::sin(0.7 * t + 1.0));
    set_channel(take, f, "BrowInnerUp", 0.5 + 0.5 * std::cos(0.4 * t));
  }
  return take;
}

class FaceKit : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_ = std::make_unique<FaceModel>(test::ict_kit());
    layout_ =
        std::make_unique<MarkerLayout>(read_marker_layout(test::ict_kit() / "markers/ict39.json"));
    actor_ =
        std::make_unique<Vertices>(read_obj_vertices(test::ict_kit() / "identities/actor.obj"));
    jaw_open_ =
        std::make_unique<Vertices>(read_obj_vertices(test::ict_kit() / "expressions/jawOpen.obj"));
  }
  static void TearDownTestSuite() {
    model_.reset();
    layout_.reset();
    actor_.reset();
    jaw_open_.reset();
  }
  static const FaceModel& model() { return *model_; }
  static const MarkerLayout& layout() { return *layout_; }
  static const Vertices& actor() { return *actor_; }
  static const Vertices& neutral() { return model_->neutral().V; }
  /// jawOpen − neutral, from the files in double.
  static Vertices jaw_open_delta() { return *jaw_open_ - model_->neutral().V; }

  static std::unique_ptr<FaceModel> model_;
  static std::unique_ptr<MarkerLayout> layout_;
  static std::unique_ptr<Vertices> actor_;
  static std::unique_ptr<Vertices> jaw_open_;
};

std::unique_ptr<FaceModel> FaceKit::model_;
std::unique_ptr<MarkerLayout> FaceKit::layout_;
std::unique_ptr<Vertices> FaceKit::actor_;
std::unique_ptr<Vertices> FaceKit::jaw_open_;

TEST_F(FaceKit, ModelHasTheIctKit) {
  EXPECT_EQ(model().vertex_count(), 26719u);
  EXPECT_EQ(model().expression_count(), 53u);
  EXPECT_GE(model().expression_index("jawOpen"), 0);
  EXPECT_EQ(model().expression_index("TongueOut"), -1);
  EXPECT_GT(model().neutral().face_count(), 0u);
}

TEST_F(FaceKit, EvaluateAtMatchesEvaluate) {
  std::vector<double> w(model().expression_count());
  for (std::size_t e = 0; e < w.size(); ++e) w[e] = 0.1 + 0.8 * std::sin(static_cast<double>(e));
  Vertices full;
  model().evaluate(actor(), w, full);
  const std::vector<int> picked = {0, 5533, 5517, 17039, 26718};
  Vertices some;
  model().evaluate_at(actor(), w, picked, some);
  ASSERT_EQ(some.rows(), 5);
  for (std::size_t i = 0; i < picked.size(); ++i) {
    EXPECT_LT((some.row(static_cast<Eigen::Index>(i)) - full.row(picked[i])).norm(), 1e-12);
  }
  const std::vector<int> bad = {26719};
  EXPECT_THROW(model().evaluate_at(actor(), w, bad, some), InvalidInputError);
  EXPECT_THROW(model().evaluate(actor().topRows(10), w, full), InvalidInputError);
  EXPECT_THROW(model().evaluate(actor(), std::vector<double>(52, 0.0), full), InvalidInputError);
}

TEST_F(FaceKit, JawOpenOnNeutralGivesTheJawOpenShape) {
  Take take = live_link_take(2);
  set_channel(take, 1, "JawOpen", 1.0);
  const SynthResult r = synth(model(), layout(), neutral(), take);
  ASSERT_EQ(r.markers.frame_count(), 2u);
  ASSERT_EQ(r.markers.marker_count(), layout().markers.size());
  EXPECT_EQ(r.markers.units, Units::Centimetres);
  double moved = 0.0;
  for (std::size_t m = 0; m < layout().markers.size(); ++m) {
    const int v = layout().markers[m].vertex;
    EXPECT_EQ(r.markers.marker_names[m], layout().markers[m].name);
    ASSERT_TRUE(r.markers.is_valid(0, m) && r.markers.is_valid(1, m));
    EXPECT_LT((r.markers.position(0, m) - neutral().row(v).transpose()).norm(), kTolerance);
    EXPECT_LT((r.markers.position(1, m) - jaw_open_->row(v).transpose()).norm(), kTolerance) << m;
    moved = std::max(moved, (jaw_open_->row(v) - neutral().row(v)).norm());
  }
  EXPECT_GT(moved, 0.5);  // jawOpen moves the chin markers by centimetres
}

TEST_F(FaceKit, JawOpenOnTheActorAddsTheDelta) {
  Take take = live_link_take(2);
  set_channel(take, 1, "JawOpen", 1.0);
  const SynthResult r = synth(model(), layout(), actor(), take);
  const Vertices delta = jaw_open_delta();
  for (std::size_t m = 0; m < layout().markers.size(); ++m) {
    const int v = layout().markers[m].vertex;
    const Eigen::Vector3d expected = (actor().row(v) + delta.row(v)).transpose();
    EXPECT_LT((r.markers.position(1, m) - expected).norm(), kTolerance) << m;
  }
}

TEST_F(FaceKit, GroundTruthIsTargetPlusDeltaEverywhere) {
  Take take = live_link_take(2);
  set_channel(take, 1, "JawOpen", 1.0);
  const Vertices target = read_obj_vertices(test::ict_kit() / "identities/target_a.obj");
  const GroundTruth truth(model(), target, expression_track(take, model()));
  ASSERT_EQ(truth.frame_count(), 2u);
  Vertices surface;
  ASSERT_TRUE(truth.frame(1, surface));
  const Vertices expected = target + jaw_open_delta();
  EXPECT_LT((surface - expected).rowwise().norm().maxCoeff(), kTolerance);
  ASSERT_TRUE(truth.frame(0, surface));
  EXPECT_LT((surface - target).rowwise().norm().maxCoeff(), 1e-12);
  const std::vector<int> lips = {5533, 5517};
  Vertices at;
  ASSERT_TRUE(truth.frame_at(1, lips, at));
  EXPECT_LT((at.row(0) - expected.row(5533)).norm(), kTolerance);
  EXPECT_LT((at.row(1) - expected.row(5517)).norm(), kTolerance);
  EXPECT_THROW(truth.frame(2, surface), InvalidInputError);
}

TEST_F(FaceKit, ScaledIdentityScalesAboutTheBoxCentre) {
  const Vertices target = read_obj_vertices(test::ict_kit() / "identities/target_a.obj");
  const Eigen::Vector3d A(1.15, 0.9, 1.05);
  const Vertices scaled = scaled_identity(target, A);
  ASSERT_EQ(scaled.rows(), target.rows());
  const Eigen::RowVector3d centre =
      0.5 * (target.colwise().minCoeff() + target.colwise().maxCoeff());
  const Eigen::RowVector3d scaled_centre =
      0.5 * (scaled.colwise().minCoeff() + scaled.colwise().maxCoeff());
  EXPECT_LT((scaled_centre - centre).norm(), 1e-12);
  // Any difference of two vertices is scaled by A.
  for (const auto& [u, v] : {std::pair{0, 5533}, std::pair{100, 20000}, std::pair{5517, 11247}}) {
    const Eigen::RowVector3d d = target.row(u) - target.row(v);
    const Eigen::RowVector3d expected(A[0] * d[0], A[1] * d[1], A[2] * d[2]);
    EXPECT_LT((scaled.row(u) - scaled.row(v) - expected).norm(), 1e-12) << u << " " << v;
  }
  EXPECT_THROW(scaled_identity(target, Eigen::Vector3d(1.0, 0.0, 1.0)), InvalidInputError);
  EXPECT_THROW(scaled_identity(target, Eigen::Vector3d(1.0, -1.0, 1.0)), InvalidInputError);
}

TEST_F(FaceKit, GroundTruthOfAScaledTargetMovesByTheScaledDeltas) {
  Take take = live_link_take(2);
  set_channel(take, 1, "JawOpen", 1.0);
  const Eigen::Vector3d A(1.15, 0.9, 1.05);
  const Vertices target =
      scaled_identity(read_obj_vertices(test::ict_kit() / "identities/target_a.obj"), A);
  const GroundTruth truth(model(), target, expression_track(take, model()), A);
  EXPECT_EQ(truth.motion_scale(), A);
  const Vertices delta = jaw_open_delta();
  Vertices surface;
  ASSERT_TRUE(truth.frame(1, surface));
  // The lower inner lip moves by A · Δ (down and forward with the jaw), not by Δ.
  for (const int v : {5517, 5533, 0, 11247}) {
    const Eigen::RowVector3d expected(A[0] * delta(v, 0), A[1] * delta(v, 1), A[2] * delta(v, 2));
    EXPECT_LT((surface.row(v) - target.row(v) - expected).norm(), kTolerance) << v;
  }
  EXPECT_GT((A[1] * delta.row(5517) - delta.row(5517)).norm(), 0.05);  // a visible difference
  const std::vector<int> lips = {5533, 5517};
  Vertices at;
  ASSERT_TRUE(truth.frame_at(1, lips, at));
  EXPECT_LT((at.row(0) - surface.row(5533)).norm(), 1e-12);
  EXPECT_LT((at.row(1) - surface.row(5517)).norm(), 1e-12);
  ASSERT_TRUE(truth.frame(0, surface));
  EXPECT_LT((surface - target).rowwise().norm().maxCoeff(), 1e-12);
}

TEST_F(FaceKit, BrowInnerUpAndCheekPuffDriveBothSidesTongueOutNothing) {
  Take take = live_link_take(2);
  set_channel(take, 0, "BrowInnerUp", 0.7);
  set_channel(take, 0, "CheekPuff", 0.3);
  set_channel(take, 1, "TongueOut", 1.0);
  const ExpressionTrack track = expression_track(take, model());
  auto weight = [&](std::size_t f, const char* name) {
    return track.frame(f)[static_cast<std::size_t>(model().expression_index(name))];
  };
  EXPECT_DOUBLE_EQ(weight(0, "browInnerUp_L"), 0.7);
  EXPECT_DOUBLE_EQ(weight(0, "browInnerUp_R"), 0.7);
  EXPECT_DOUBLE_EQ(weight(0, "cheekPuff_L"), 0.3);
  EXPECT_DOUBLE_EQ(weight(0, "cheekPuff_R"), 0.3);
  double sum0 = 0.0, sum1 = 0.0;
  for (const double w : track.frame(0)) sum0 += w;
  for (const double w : track.frame(1)) sum1 += w;
  EXPECT_DOUBLE_EQ(sum0, 2.0);
  EXPECT_EQ(sum1, 0.0);
}

TEST_F(FaceKit, LostTrackingFrameHasAllMarkersInvalid) {
  Take take = live_link_take(3);
  set_channel(take, 0, "JawOpen", 0.5);
  take.frame_valid[1] = 0;
  std::fill_n(take.channels.begin() + static_cast<std::ptrdiff_t>(take.channel_count()),
              take.channel_count(), std::nan(""));
  SynthOptions options;
  options.noise_mm = 0.3;
  const SynthResult r = synth(model(), layout(), actor(), take, options);
  EXPECT_EQ(r.lost_frames, 1u);
  for (std::size_t m = 0; m < r.markers.marker_count(); ++m) {
    EXPECT_TRUE(r.markers.is_valid(0, m));
    EXPECT_FALSE(r.markers.is_valid(1, m));
    EXPECT_EQ(r.markers.valid[1 * r.markers.marker_count() + m], 0);
    EXPECT_TRUE(r.markers.is_valid(2, m));
  }
  const GroundTruth truth(model(), actor(), r.expressions);
  Vertices surface;
  EXPECT_TRUE(truth.frame(0, surface));
  EXPECT_FALSE(truth.frame(1, surface));
}

TEST_F(FaceKit, NoiseHasTheRequestedSigmaAndTheSeedReproducesIt) {
  const Take take = wandering_take(1500);
  const SynthResult clean = synth(model(), layout(), actor(), take);
  SynthOptions options;
  options.noise_mm = 0.8;
  options.seed = 42;
  const SynthResult noisy = synth(model(), layout(), actor(), take, options);
  double sum = 0.0, sum2 = 0.0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < clean.markers.positions.size(); ++i) {
    const Eigen::Vector3d e_mm = 10.0 * (noisy.markers.positions[i] - clean.markers.positions[i]);
    for (int c = 0; c < 3; ++c) {
      sum += e_mm[c];
      sum2 += e_mm[c] * e_mm[c];
      ++n;
    }
  }
  const double mean = sum / static_cast<double>(n);
  const double sd = std::sqrt(sum2 / static_cast<double>(n) - mean * mean);
  EXPECT_NEAR(sd, 0.8, 0.05 * 0.8);
  EXPECT_NEAR(mean, 0.0, 0.01);

  const SynthResult again = synth(model(), layout(), actor(), take, options);
  EXPECT_EQ(again.markers.positions, noisy.markers.positions);
  options.seed = 43;
  const SynthResult other = synth(model(), layout(), actor(), take, options);
  EXPECT_NE(other.markers.positions, noisy.markers.positions);
}

TEST_F(FaceKit, DropoutsComeNearTheRequestedRateInBursts) {
  const Take take = wandering_take(3000);
  SynthOptions options;
  options.dropout_rate = 0.08;
  options.dropout_burst_frames = 6.0;
  options.seed = 7;
  const SynthResult r = synth(model(), layout(), actor(), take, options);
  const std::size_t samples = r.markers.valid.size();
  const auto invalid =
      static_cast<std::size_t>(std::count(r.markers.valid.begin(), r.markers.valid.end(), 0));
  EXPECT_EQ(invalid, r.dropouts);
  const double rate = static_cast<double>(r.dropouts) / static_cast<double>(samples);
  EXPECT_NEAR(rate, 0.08, 0.015);
  ASSERT_GT(r.dropout_bursts, 0u);
  const double burst = static_cast<double>(r.dropouts) / static_cast<double>(r.dropout_bursts);
  EXPECT_NEAR(burst, 6.0, 1.0);
  for (std::size_t i = 0; i < samples; ++i) {
    if (r.markers.valid[i] == 0) {
      EXPECT_TRUE(std::isnan(r.markers.positions[i].x()));
    }
  }
  const SynthResult again = synth(model(), layout(), actor(), take, options);
  EXPECT_EQ(again.markers.valid, r.markers.valid);

  options.dropout_rate = 0.9;  // beyond what bursts of 6 frames can drop
  EXPECT_THROW(synth(model(), layout(), actor(), take, options), InvalidInputError);
}

TEST_F(FaceKit, SyntheticHeadMotionStaysInBoundsAndMovesMarkersRigidly) {
  const Take take = wandering_take(1800);  // 60 s
  const SynthResult still = synth(model(), layout(), actor(), take);
  SynthOptions options;
  options.head_motion = HeadMotion::Synthetic;
  options.head_translation_mm = 15.0;
  options.head_rotation_deg = 8.0;
  options.seed = 3;
  const SynthResult moving = synth(model(), layout(), actor(), take, options);
  ASSERT_EQ(moving.head_poses.size(), take.frame_count());

  const double bound_rad = 8.0 * std::numbers::pi / 180.0;
  double most_d = 0.0, most_angle = 0.0, worst_marker = 0.0;
  for (std::size_t f = 0; f < take.frame_count(); ++f) {
    const Eigen::Isometry3d& pose = moving.head_poses[f];
    const Eigen::Matrix3d R = pose.linear();
    EXPECT_LT((R * R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    // R = Ry(yaw) Rx(pitch) Rz(roll)
    const double yaw = std::atan2(R(0, 2), R(2, 2));
    const double pitch = -std::asin(R(1, 2));
    const double roll = std::atan2(R(1, 0), R(1, 1));
    for (const double a : {yaw, pitch, roll}) {
      EXPECT_LE(std::abs(a), bound_rad + 1e-12);
      most_angle = std::max(most_angle, std::abs(a));
    }
    const Eigen::Vector3d d_mm = 10.0 * (pose * moving.pivot - moving.pivot);
    EXPECT_LE(d_mm.cwiseAbs().maxCoeff(), 15.0 + 1e-9);
    most_d = std::max(most_d, d_mm.cwiseAbs().maxCoeff());
    for (std::size_t m = 0; m < moving.markers.marker_count(); ++m) {
      const Eigen::Vector3d expected =
          pose.linear() * still.markers.position(f, m) + pose.translation();
      worst_marker = std::max(worst_marker, (moving.markers.position(f, m) - expected).norm());
    }
  }
  EXPECT_LT(worst_marker, 1e-9);
  EXPECT_GT(most_d, 0.3 * 15.0);  // the path does move
  EXPECT_GT(most_angle, 0.3 * bound_rad);
  for (const auto& pose : still.head_poses)
    EXPECT_TRUE(pose.isApprox(Eigen::Isometry3d::Identity()));
}

TEST_F(FaceKit, TakeHeadMotionTurnsAboutThePivot) {
  Take take = live_link_take(2);
  set_channel(take, 1, "HeadYaw", 0.2);
  SynthOptions options;
  options.head_motion = HeadMotion::Take;
  const SynthResult r = synth(model(), layout(), actor(), take, options);
  EXPECT_TRUE(r.head_poses[0].isApprox(Eigen::Isometry3d::Identity()));
  const Eigen::Matrix3d expected =
      Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  EXPECT_LT((r.head_poses[1].linear() - expected).norm(), 1e-12);
  EXPECT_LT((r.head_poses[1] * r.pivot - r.pivot).norm(), 1e-12);
}

TEST_F(FaceKit, ResamplingInterpolatesWeightsAndKeepsGaps) {
  Take take = live_link_take(5);
  set_channel(take, 1, "JawOpen", 1.0);
  take.frame_valid[3] = 0;
  const Take up = resample_channels(take, 60.0);
  ASSERT_EQ(up.frame_count(), 9u);
  EXPECT_DOUBLE_EQ(up.rate_hz, 60.0);
  const auto jaw = static_cast<std::size_t>(up.channel_index("JawOpen"));
  EXPECT_NEAR(up.channel(1, jaw), 0.5, 1e-12);
  EXPECT_NEAR(up.channel(2, jaw), 1.0, 1e-12);
  EXPECT_NEAR(up.channel(3, jaw), 0.5, 1e-12);
  // Output frames 5, 6, 7 lean on lost input frame 3.
  const std::vector<std::uint8_t> expected_valid = {1, 1, 1, 1, 1, 0, 0, 0, 1};
  EXPECT_EQ(up.frame_valid, expected_valid);

  SynthOptions options;
  options.rate_hz = 60.0;
  const SynthResult r = synth(model(), layout(), actor(), take, options);
  EXPECT_EQ(r.markers.frame_count(), 9u);
  EXPECT_DOUBLE_EQ(r.markers.rate_hz, 60.0);
  EXPECT_EQ(r.lost_frames, 3u);
  EXPECT_THROW(resample_channels(take, 0.0), InvalidInputError);
}

TEST_F(FaceKit, BadOptionsAndInputsThrow) {
  const Take take = live_link_take(2);
  SynthOptions options;
  options.noise_mm = -1.0;
  EXPECT_THROW(synth(model(), layout(), actor(), take, options), InvalidInputError);
  options = {};
  options.dropout_burst_frames = 0.5;
  EXPECT_THROW(synth(model(), layout(), actor(), take, options), InvalidInputError);
  EXPECT_THROW(synth(model(), layout(), actor().topRows(100), take), InvalidInputError);
  Take markers_only;
  markers_only.rate_hz = 30.0;
  markers_only.channel_names = {"Foo"};
  markers_only.timestamps_s = {0.0};
  markers_only.timecodes = {std::nullopt};
  markers_only.frame_valid = {1};
  markers_only.channels = {0.0};
  EXPECT_THROW(synth(model(), layout(), actor(), markers_only), InvalidInputError);
}

TEST_F(FaceKit, AlexRom3WritesC3dAndTrcThatReadBack) {
  const Take take = read_live_link_csv(test::data_path("takes/arkit/alex_rom_3.csv"));
  SynthOptions options;
  options.noise_mm = 0.5;
  options.dropout_rate = 0.02;
  options.head_motion = HeadMotion::Synthetic;
  const SynthResult r = synth(model(), layout(), actor(), take, options);
  EXPECT_EQ(r.markers.frame_count(), take.frame_count());
  EXPECT_EQ(r.markers.marker_count(), 39u);

  const auto dir =
      std::filesystem::temp_directory_path() / ("facerelay_kit_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  write_c3d(dir / "alex_rom_3.c3d", r.markers);
  write_trc(dir / "alex_rom_3.trc", r.markers);
  for (const Take& back : {read_c3d(dir / "alex_rom_3.c3d"), read_trc(dir / "alex_rom_3.trc")}) {
    EXPECT_EQ(back.frame_count(), r.markers.frame_count());
    ASSERT_EQ(back.marker_count(), r.markers.marker_count());
    EXPECT_EQ(back.marker_names, r.markers.marker_names);
    EXPECT_NEAR(back.rate_hz, r.markers.rate_hz, 1e-3);
    std::size_t valid_back = 0, valid_synth = 0;
    for (std::size_t f = 0; f < back.frame_count(); ++f) {
      for (std::size_t m = 0; m < back.marker_count(); ++m) {
        valid_back += back.is_valid(f, m) ? 1 : 0;
        valid_synth += r.markers.is_valid(f, m) ? 1 : 0;
      }
    }
    EXPECT_EQ(valid_back, valid_synth);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace facerelay
