#include "core/remapper.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <memory>
#include <random>
#include <span>
#include <stdexcept>
#include <utility>
#include <vector>

#include "allocation_counter.h"
#include "core/compiled_rig.h"
#include "core/errors.h"
#include "core/example_correction.h"
#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/rig_builder.h"
#include "test_data.h"

namespace facerelay {
namespace {

using Markers = std::vector<Eigen::Vector3d>;

RemapperOptions with(Retarget retarget, bool apply_head_pose) {
  RemapperOptions options;
  options.retarget = retarget;
  options.apply_head_pose = apply_head_pose;
  return options;
}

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
    build_ =
        std::make_unique<BuildResult>(build_weights(*target_, *layout_, ict_rig_build_options()));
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
    const Eigen::Vector3d axis =
        Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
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
    for (std::size_t i = 0; i < a.size(); ++i)
      d = std::max(d, std::abs(double(a[i]) - double(b[i])));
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
  EXPECT_THROW(remapper.apply(std::span<const Eigen::Vector3d>(neutral_), {}, out),
               std::logic_error);
}

TEST_F(RemapperTest, NeutralGivesTheRestPoseExactly) {
  Remapper remapper(rig_);
  remapper.calibrate(neutral_);
  std::vector<float> out = output();
  const FrameResult r = remapper.apply(std::span<const Eigen::Vector3d>(neutral_), {}, out);
  EXPECT_TRUE(r.head_fit_ok);
  EXPECT_EQ(r.filled, 0);
  EXPECT_TRUE(out == rig_->rest);
}

// The compiled path against the steps one by one, in double, with the BuildResult's W.
TEST_F(RemapperTest, FrameEqualsTheUncompiledSteps) {
  std::mt19937 rng(7);
  std::normal_distribution<double> normal(0.0, 0.3);
  const std::size_t K = neutral_.size();
  Markers face = neutral_;
  for (std::size_t k = 0; k < K; ++k) {
    if (std::find(rig_->rigid_markers.begin(), rig_->rigid_markers.end(), int(k)) !=
        rig_->rigid_markers.end()) {
      continue;
    }
    face[k] += Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  }
  const RigidTransform pose = random_pose(rng);
  const Markers frame = moved(face, pose);
  std::vector<std::uint8_t> validity(K, 1);
  validity[20] = 0;

  Vertices actor_key(static_cast<Eigen::Index>(K), 3);
  for (std::size_t k = 0; k < K; ++k) actor_key.row(Eigen::Index(k)) = neutral_[k].transpose();
  for (const Retarget retarget : {Retarget::identity, Retarget::eq6, Retarget::global_affine}) {
    Remapper remapper(rig_, with(retarget, false));
    remapper.calibrate(neutral_);
    std::vector<float> out = output();
    const FrameResult r = remapper.apply(std::span<const Eigen::Vector3d>(frame), validity, out);
    EXPECT_EQ(r.filled, 1);
    EXPECT_TRUE(r.head_fit_ok);
    EXPECT_LT((r.head_pose.R - pose.R).norm(), 1e-9);
    EXPECT_LT((r.head_pose.t - pose.t).norm(), 1e-9);

    // 1. stabilise
    std::vector<Eigen::Vector3d> rigid_neutral, rigid_frame;
    for (const int m : rig_->rigid_markers) {
      rigid_neutral.push_back(neutral_[std::size_t(m)]);
      rigid_frame.push_back(frame[std::size_t(m)]);
    }
    const RigidTransform fit = *rigid_fit(rigid_neutral, rigid_frame);
    Markers head(K);
    for (std::size_t k = 0; k < K; ++k) head[k] = fit.apply_inverse(frame[k]);
    // 2. fill
    GapFiller filler(neutral_, rig_->key_triangles);
    EXPECT_EQ(filler.fill(head, validity), 1u);
    // 3. motions, retargeted
    const std::vector<Eigen::Matrix3d> R =
        retarget == Retarget::eq6
            ? local_frame_retarget(actor_key, rig_->key_rest, rig_->key_triangles)
        : retarget == Retarget::global_affine
            ? std::vector<Eigen::Matrix3d>(K, global_affine_retarget(actor_key, rig_->key_rest))
            : std::vector<Eigen::Matrix3d>(K, Eigen::Matrix3d::Identity());
    Eigen::MatrixXd m(Eigen::Index(K), 3);
    for (std::size_t k = 0; k < K; ++k)
      m.row(Eigen::Index(k)) = (R[k] * (head[k] - neutral_[k])).transpose();
    // 4. rest + W · m1
    const Eigen::MatrixXd expected = target_->V + build_->W * m;
    double worst = 0.0;
    for (Eigen::Index v = 0; v < expected.rows(); ++v) {
      for (int c = 0; c < 3; ++c) {
        worst =
            std::max(worst, std::abs(expected(v, c) - out[3 * std::size_t(v) + std::size_t(c)]));
      }
    }
    EXPECT_LT(worst, 1e-4) << "retarget " << int(retarget);
    EXPECT_GT((build_->W * m).norm(), 1.0);  // the frame does move the face
  }
}

TEST_F(RemapperTest, RigidMotionIsRemovedOrApplied) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 3; ++trial) {
    const RigidTransform pose = random_pose(rng);
    const Markers frame = moved(neutral_, pose);
    std::vector<float> out = output();

    Remapper removed(rig_);
    removed.calibrate(neutral_);
    const FrameResult r = removed.apply(std::span<const Eigen::Vector3d>(frame), {}, out);
    EXPECT_TRUE(r.head_fit_ok);
    EXPECT_LT((r.head_pose.R - pose.R).norm(), 1e-9);
    EXPECT_LT(max_difference(out, rig_->rest), 1e-5);

    Remapper applied(rig_, with(Retarget::identity, true));
    applied.calibrate(neutral_);
    applied.apply(std::span<const Eigen::Vector3d>(frame), {}, out);
    double worst = 0.0;
    for (std::size_t v = 0; v < rig_->vertex_count; ++v) {
      const Eigen::Vector3d rest(rig_->rest[3 * v], rig_->rest[3 * v + 1], rig_->rest[3 * v + 2]);
      const Eigen::Vector3d want = pose.apply(rest);
      for (int c = 0; c < 3; ++c)
        worst = std::max(worst, std::abs(want[c] - out[3 * v + std::size_t(c)]));
    }
    EXPECT_LT(worst, 1e-4);
  }
}

TEST_F(RemapperTest, DroppedOrNaNMarkerIsFilledAndOutputStaysFinite) {
  Remapper remapper(rig_);
  remapper.calibrate(neutral_);
  std::mt19937 rng(3);
  const Markers frame = moved(neutral_, random_pose(rng));
  std::vector<float> out = output();
  std::vector<std::uint8_t> validity(neutral_.size(), 1);
  validity[25] = 0;
  FrameResult r = remapper.apply(std::span<const Eigen::Vector3d>(frame), validity, out);
  EXPECT_EQ(r.filled, 1);
  EXPECT_TRUE(std::all_of(out.begin(), out.end(), [](float x) { return std::isfinite(x); }));

  Markers with_nan = frame;
  with_nan[25].x() = std::numeric_limits<double>::quiet_NaN();
  with_nan[rig_->rigid_markers[0]].y() = std::numeric_limits<double>::infinity();
  r = remapper.apply(std::span<const Eigen::Vector3d>(with_nan), {}, out);
  EXPECT_EQ(r.filled, 2);
  EXPECT_TRUE(r.head_fit_ok);
  EXPECT_TRUE(std::all_of(out.begin(), out.end(), [](float x) { return std::isfinite(x); }));
  EXPECT_LT(max_difference(out, rig_->rest), 1e-4);  // pure head motion, filled from it

  const Markers all_nan(neutral_.size(), Eigen::Vector3d::Constant(std::nan("")));
  r = remapper.apply(std::span<const Eigen::Vector3d>(all_nan), {}, out);
  EXPECT_FALSE(r.head_fit_ok);
  EXPECT_EQ(r.filled, int(neutral_.size()));
  EXPECT_TRUE(std::all_of(out.begin(), out.end(), [](float x) { return std::isfinite(x); }));
}

TEST_F(RemapperTest, ApplyDoesNotAllocateAndIsDeterministic) {
  Remapper remapper(rig_, with(Retarget::eq6, true));
  remapper.calibrate(neutral_);
  std::mt19937 rng(5);
  const Markers a = moved(neutral_, random_pose(rng));
  const Markers b = moved(neutral_, random_pose(rng));
  std::vector<float> a_floats;
  for (const Eigen::Vector3d& x : a)
    a_floats.insert(a_floats.end(), {float(x.x()), float(x.y()), float(x.z())});
  std::vector<std::uint8_t> validity(neutral_.size(), 1);
  validity[30] = 0;
  std::vector<float> first = output(), again = output(), from_floats = output();

  test::AllocationCounter counter;
  remapper.apply(std::span<const Eigen::Vector3d>(a), validity, first);
  remapper.apply(std::span<const Eigen::Vector3d>(b), {}, again);
  remapper.apply(std::span<const Eigen::Vector3d>(a), validity, again);
  remapper.apply(std::span<const float>(a_floats), validity, from_floats);
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(first == again);
  EXPECT_LT(max_difference(first, from_floats), 1e-4);
}

TEST_F(RemapperTest, WrongSizesAreRejected) {
  Remapper remapper(rig_);
  EXPECT_THROW(remapper.calibrate(std::span<const Eigen::Vector3d>(neutral_).first(10)),
               InvalidInputError);
  remapper.calibrate(neutral_);
  std::vector<float> out = output();
  std::vector<float> short_out(10);
  EXPECT_THROW(remapper.apply(std::span<const Eigen::Vector3d>(neutral_), {}, short_out),
               InvalidInputError);
  std::vector<std::uint8_t> validity(3, 1);
  EXPECT_THROW(remapper.apply(std::span<const Eigen::Vector3d>(neutral_), validity, out),
               InvalidInputError);
  EXPECT_THROW(Remapper(std::shared_ptr<const Rig>()), InvalidInputError);
}

TEST_F(RemapperTest, RecalibrationAndMissingNeutralMarkers) {
  Remapper remapper(rig_);
  std::vector<std::uint8_t> validity(neutral_.size(), 1);
  validity[12] = 0;
  Markers neutral = neutral_;
  neutral[12] = Eigen::Vector3d::Constant(std::nan(""));
  remapper.calibrate(neutral, validity);
  EXPECT_TRUE(remapper.actor_neutral()[12].allFinite());
  // The actor and target_a differ by millimetres near the face, not centimetres.
  EXPECT_LT((remapper.actor_neutral()[12] - neutral_[12]).norm(), 2.0);

  std::mt19937 rng(9);
  const RigidTransform shift = random_pose(rng);
  const Markers other_actor = moved(neutral_, shift);  // a new calibration, elsewhere
  remapper.calibrate(other_actor);
  std::vector<float> out = output();
  const FrameResult r = remapper.apply(std::span<const Eigen::Vector3d>(other_actor), {}, out);
  EXPECT_TRUE(out == rig_->rest);
  EXPECT_LT((r.head_pose.R - Eigen::Matrix3d::Identity()).norm(), 1e-9);
}

// The rig from target_a driven by the actor's jawOpen markers opens target_a's mouth.
TEST_F(RemapperTest, ActorJawOpenOpensTheTargetsMouth) {
  std::vector<double> weights(model_->expression_count(), 0.0);
  const int jaw = model_->expression_index("jawOpen");
  ASSERT_GE(jaw, 0);
  weights[std::size_t(jaw)] = 1.0;
  Vertices at_markers;
  model_->evaluate_at(*actor_, weights, vertices_, at_markers);
  Markers frame;
  for (Eigen::Index k = 0; k < at_markers.rows(); ++k)
    frame.push_back(at_markers.row(k).transpose());
  const std::vector<int> lips{5533, 5517};
  Vertices truth;
  model_->evaluate_at(target_->V, weights, lips, truth);

  for (const Retarget retarget : {Retarget::identity, Retarget::eq6, Retarget::global_affine}) {
    Remapper remapper(rig_, with(retarget, false));
    remapper.calibrate(neutral_);
    std::vector<float> out = output();
    remapper.apply(std::span<const Eigen::Vector3d>(frame), {}, out);
    const auto position = [&](int v) {
      return Eigen::Vector3d(out[3 * std::size_t(v)], out[3 * std::size_t(v) + 1],
                             out[3 * std::size_t(v) + 2]);
    };
    const double rest_gap = (target_->V.row(5533) - target_->V.row(5517)).norm();
    const double true_gap = (truth.row(0) - truth.row(1)).norm();
    const double gap = (position(5533) - position(5517)).norm();
    std::cout << "jawOpen lip gap (retarget " << int(retarget) << "): rest " << rest_gap
              << " cm, remapped " << gap << " cm, true " << true_gap << " cm\n";
    EXPECT_GT(gap - rest_gap, 0.5 * (true_gap - rest_gap));
  }
}

/// target_a's rig with the example correction (and so the marker model) fitted on the
/// model's 53 expressions with the ridge `ridge` and the marker model's `model_ridge`.
std::shared_ptr<const Rig> fitted_rig(const Rig& rig, const FaceModel& model, double ridge,
                                      double model_ridge) {
  std::vector<Vertices> examples;
  for (std::size_t e = 0; e < model.expression_count(); ++e) examples.push_back(model.delta(e));
  ExampleCorrectionOptions options;
  options.ridge = ridge;
  options.marker_model_ridge = model_ridge;
  Rig out = rig;
  out.correction = fit_example_correction(out.W, out.marker_vertices, examples, options);
  return std::make_shared<const Rig>(std::move(out));
}

/// fitted_rig with the default options, made on first use and kept for the program.
std::shared_ptr<const Rig> corrected_rig(const Rig& rig, const FaceModel& model) {
  static const std::shared_ptr<const Rig> corrected = fitted_rig(
      rig, model, ExampleCorrectionOptions{}.ridge, ExampleCorrectionOptions{}.marker_model_ridge);
  return corrected;
}

/// The angle of R_a R_bᵀ, in degrees.
double angle_degrees(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle() * 180.0 / std::acos(-1.0);
}

/// The actor's markers under browInnerUp_L, browInnerUp_R and jawOpen at weight 1, and
/// target_a under the same weights (the truth the rig should give).
struct ExpressionFrame {
  Markers markers;
  Vertices truth;
};

ExpressionFrame brow_and_jaw(const FaceModel& model, const Vertices& actor, const Vertices& target,
                             const std::vector<int>& marker_vertices) {
  std::vector<double> weights(model.expression_count(), 0.0);
  for (const char* name : {"browInnerUp_L", "browInnerUp_R", "jawOpen"}) {
    const int e = model.expression_index(name);
    EXPECT_GE(e, 0) << name;
    if (e >= 0) weights[std::size_t(e)] = 1.0;
  }
  ExpressionFrame frame;
  Vertices at_markers;
  model.evaluate_at(actor, weights, marker_vertices, at_markers);
  for (Eigen::Index k = 0; k < at_markers.rows(); ++k) {
    frame.markers.push_back(at_markers.row(k).transpose());
  }
  model.evaluate(target, weights, frame.truth);
  return frame;
}

/// A head motion of 4° about a tilted axis and 2 mm (the data is in cm).
RigidTransform small_head_motion() {
  RigidTransform pose;
  pose.R =
      Eigen::AngleAxisd(4.0 * std::acos(-1.0) / 180.0, Eigen::Vector3d(0.3, 1.0, 0.2).normalized())
          .toRotationMatrix();
  pose.t = 0.2 * Eigen::Vector3d(0.6, -0.48, 0.64);
  return pose;
}

/// RMS distance of out from truth over the face's vertices 0–6705.
double face_rms(std::span<const float> out, const Vertices& truth) {
  constexpr std::size_t face_vertices = 6706;
  double s = 0.0;
  for (std::size_t v = 0; v < face_vertices; ++v) {
    for (int c = 0; c < 3; ++c) {
      const double d = out[3 * v + std::size_t(c)] - truth(Eigen::Index(v), c);
      s += d * d;
    }
  }
  return std::sqrt(s / double(face_vertices));
}

/// The head pose the Remapper on `rig` finds for `frame`, and its output.
struct PoseFit {
  FrameResult result;
  std::vector<float> out;
};

// A brow raise moves the forehead markers ict39 lists as rigid: the rigid markers alone
// take part of it for head motion; the fit with the marker model does not. The marker
// model's ridge (default 1e-3) shrinks the examples' marker motion a little, and the pose
// keeps about 0.01° and 0.02 mm of it (the Gauss–Newton has converged by then: more
// passes change it by under 1e-6 mm; at a ridge of 0.01 it kept 0.05° and 0.14 mm); with
// a marker-model ridge of 1e-6 the pose is nearly exact.
TEST_F(RemapperTest, ExpressionAwareHeadFitFindsThePoseUnderAnExpression) {
  const ExpressionFrame expression = brow_and_jaw(*model_, *actor_, target_->V, vertices_);
  const RigidTransform pose = small_head_motion();
  const Markers frame = moved(expression.markers, pose);
  const auto fit = [&](const std::shared_ptr<const Rig>& rig, bool expression_aware) {
    RemapperOptions options;
    options.expression_aware_head_fit = expression_aware;
    Remapper remapper(rig, options);
    remapper.calibrate(neutral_);
    PoseFit fit{{}, output()};
    fit.result = remapper.apply(std::span<const Eigen::Vector3d>(frame), {}, fit.out);
    EXPECT_TRUE(fit.result.head_fit_ok);
    return fit;
  };
  const auto report = [&](const char* what, const PoseFit& f) {
    std::cout << what << ": head pose error " << angle_degrees(f.result.head_pose.R, pose.R)
              << " deg, " << 10.0 * (f.result.head_pose.t - pose.t).norm() << " mm; face RMS "
              << 10.0 * face_rms(f.out, expression.truth) << " mm\n";
  };

  const std::shared_ptr<const Rig> rig = corrected_rig(*rig_, *model_);
  const PoseFit aware = fit(rig, true), plain = fit(rig, false);
  report("browInnerUp + jawOpen, expression-aware", aware);
  report("browInnerUp + jawOpen, rigid markers only", plain);
  const double aware_angle = angle_degrees(aware.result.head_pose.R, pose.R);
  const double plain_angle = angle_degrees(plain.result.head_pose.R, pose.R);
  const double aware_shift = (aware.result.head_pose.t - pose.t).norm();
  const double plain_shift = (plain.result.head_pose.t - pose.t).norm();
  EXPECT_LT(aware_angle, 0.2 * plain_angle);
  EXPECT_LT(aware_shift, 0.2 * plain_shift);
  EXPECT_LT(aware_angle, 0.05);
  EXPECT_LT(aware_shift, 0.005);  // 0.05 mm
  EXPECT_LT(face_rms(aware.out, expression.truth), face_rms(plain.out, expression.truth));

  const PoseFit exact = fit(fitted_rig(*rig_, *model_, 1e-4, 1e-6), true);
  report("browInnerUp + jawOpen, expression-aware, marker-model ridge 1e-6", exact);
  EXPECT_LT(angle_degrees(exact.result.head_pose.R, pose.R), 0.01);
  EXPECT_LT((exact.result.head_pose.t - pose.t).norm(), 0.001);  // 0.01 mm
}

TEST_F(RemapperTest, ExpressionAwareHeadFitKeepsTheNeutralExactAndRigidMotionsRigid) {
  const std::shared_ptr<const Rig> rig = corrected_rig(*rig_, *model_);
  ASSERT_FALSE(rig->correction.marker_model.empty());
  Remapper remapper(rig);
  ASSERT_TRUE(remapper.options().expression_aware_head_fit);
  remapper.calibrate(neutral_);
  std::vector<float> out = output();
  const FrameResult r = remapper.apply(std::span<const Eigen::Vector3d>(neutral_), {}, out);
  EXPECT_TRUE(r.head_fit_ok);
  EXPECT_EQ(r.filled, 0);
  EXPECT_TRUE(out == rig->rest);

  std::mt19937 rng(13);
  const RigidTransform pose = random_pose(rng);
  const FrameResult m =
      remapper.apply(std::span<const Eigen::Vector3d>(moved(neutral_, pose)), {}, out);
  EXPECT_TRUE(m.head_fit_ok);
  EXPECT_LT((m.head_pose.R - pose.R).norm(), 1e-9);
  EXPECT_LT((m.head_pose.t - pose.t).norm(), 1e-8);
  EXPECT_LT(max_difference(out, rig->rest), 1e-5);
}

TEST_F(RemapperTest, ExpressionAwareHeadFitFillsMissingMarkers) {
  const std::shared_ptr<const Rig> rig = corrected_rig(*rig_, *model_);
  const ExpressionFrame expression = brow_and_jaw(*model_, *actor_, target_->V, vertices_);
  const RigidTransform pose = small_head_motion();
  const Markers frame = moved(expression.markers, pose);
  std::vector<std::uint8_t> validity(neutral_.size(), 1);
  const std::vector<int> missing = {rig->rigid_markers[0], 20, 30};
  ASSERT_NE(missing[0], 20);
  ASSERT_NE(missing[0], 30);
  for (const int k : missing) validity[std::size_t(k)] = 0;

  Remapper remapper(rig);
  remapper.calibrate(neutral_);
  std::vector<float> out = output(), complete = output();
  const FrameResult r = remapper.apply(std::span<const Eigen::Vector3d>(frame), validity, out);
  remapper.apply(std::span<const Eigen::Vector3d>(frame), {}, complete);
  EXPECT_EQ(r.filled, 3);
  EXPECT_TRUE(r.head_fit_ok);
  EXPECT_TRUE(std::all_of(out.begin(), out.end(), [](float x) { return std::isfinite(x); }));
  const double rms = face_rms(out, expression.truth);
  const double complete_rms = face_rms(complete, expression.truth);
  std::cout << "browInnerUp + jawOpen, face RMS error: all markers " << 10.0 * complete_rms
            << " mm, 3 missing " << 10.0 * rms << " mm; pose error "
            << angle_degrees(r.head_pose.R, pose.R) << " deg\n";
  EXPECT_LT(rms, 2.0 * complete_rms + 0.01);
  EXPECT_LT(angle_degrees(r.head_pose.R, pose.R), 0.2);
}

// The head fit's scratch is sized by calibrate: apply still makes no allocation (through
// operator new; Eigen's own mallocs are not counted) and repeats byte for byte.
TEST_F(RemapperTest, ExpressionAwareHeadFitDoesNotAllocateAndIsDeterministic) {
  const std::shared_ptr<const Rig> rig = corrected_rig(*rig_, *model_);
  const ExpressionFrame expression = brow_and_jaw(*model_, *actor_, target_->V, vertices_);
  const Markers a = moved(expression.markers, small_head_motion());
  std::mt19937 rng(17);
  const Markers b = moved(expression.markers, random_pose(rng));
  std::vector<std::uint8_t> validity(neutral_.size(), 1);
  validity[20] = 0;
  Remapper remapper(rig, with(Retarget::identity, true));
  remapper.calibrate(neutral_);
  std::vector<float> first = output(), again = output();

  test::AllocationCounter counter;
  const FrameResult r1 = remapper.apply(std::span<const Eigen::Vector3d>(a), validity, first);
  remapper.apply(std::span<const Eigen::Vector3d>(b), {}, again);
  const FrameResult r2 = remapper.apply(std::span<const Eigen::Vector3d>(a), validity, again);
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(first == again);
  EXPECT_TRUE(r1.head_pose.R == r2.head_pose.R);
  EXPECT_TRUE(r1.head_pose.t == r2.head_pose.t);
}

// Step 4 with a correction: the corrected rig's output is the plain rig's (the same W and
// rest) plus U · (Q · m1) of the frame's motions.
TEST_F(RemapperTest, CorrectionIsAddedAfterTheWeights) {
  const std::shared_ptr<const Rig> rig = corrected_rig(*rig_, *model_);
  const ExpressionFrame expression = brow_and_jaw(*model_, *actor_, target_->V, vertices_);
  RemapperOptions options;
  options.expression_aware_head_fit = false;  // the same head pose on both rigs
  Remapper corrected(rig, options), plain(rig_, options);
  corrected.calibrate(neutral_);
  plain.calibrate(neutral_);
  std::vector<float> with = output(), without = output();
  const auto frame = std::span<const Eigen::Vector3d>(expression.markers);
  const FrameResult a = corrected.apply(frame, {}, with);
  const FrameResult b = plain.apply(frame, {}, without);
  EXPECT_TRUE(a.head_pose.R == b.head_pose.R);
  EXPECT_TRUE(a.head_pose.t == b.head_pose.t);

  std::vector<float> motion;
  for (std::size_t k = 0; k < neutral_.size(); ++k) {
    // In the head frame: the brow raise moves the rigid markers, so the pose is not I.
    const Eigen::Vector3d m = b.head_pose.apply_inverse(expression.markers[k]) - neutral_[k];
    motion.insert(motion.end(), {float(m.x()), float(m.y()), float(m.z())});
  }
  std::vector<float> want = without;
  std::vector<float> z(rig->correction.rank);
  rig->correction.apply(motion, z, want);
  EXPECT_GT(max_difference(want, without), 0.1);  // the correction moves the face
  EXPECT_LT(max_difference(with, want), 1e-4);
}

// Two Remappers on one CompiledRig (the daemon's rig registered twice), calibrated for
// two actors: each gives the bytes of a Remapper with a rig of its own, and neither's
// calibration reaches the other.
TEST_F(RemapperTest, RemappersSharingACompiledRigKeepTheirOwnCalibration) {
  const std::shared_ptr<const Rig> rig = corrected_rig(*rig_, *model_);
  const auto compiled = std::make_shared<const CompiledRig>(rig);
  Remapper first(compiled), second(compiled), alone_first(rig), alone_second(rig);
  EXPECT_EQ(&first.rig(), rig.get());
  Markers other_actor;  // a wider face: not a rigid motion of the first actor's
  for (const Eigen::Vector3d& x : neutral_) other_actor.push_back(1.05 * x);
  first.calibrate(neutral_);
  alone_first.calibrate(neutral_);
  second.calibrate(other_actor);
  alone_second.calibrate(other_actor);

  const ExpressionFrame expression = brow_and_jaw(*model_, *actor_, target_->V, vertices_);
  const auto frame = std::span<const Eigen::Vector3d>(expression.markers);
  std::vector<float> a = output(), b = output(), alone_a = output(), alone_b = output();
  first.apply(frame, {}, a);
  alone_first.apply(frame, {}, alone_a);
  second.apply(frame, {}, b);
  alone_second.apply(frame, {}, alone_b);
  EXPECT_TRUE(a == alone_a);
  EXPECT_TRUE(b == alone_b);
  EXPECT_GT(max_difference(a, b), 0.1);  // another actor's neutral: another frame
  EXPECT_GT(max_difference(a, rig->rest), 0.1);

  EXPECT_THROW(Remapper(std::shared_ptr<const CompiledRig>()), InvalidInputError);
  EXPECT_THROW(CompiledRig(std::shared_ptr<const Rig>()), InvalidInputError);
}

}  // namespace
}  // namespace facerelay
