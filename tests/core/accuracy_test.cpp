#include "core/accuracy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <random>
#include <vector>

#include "core/errors.h"

namespace facerelay {
namespace {

/// Options for a 10-vertex mesh: narrow 0–3, skin 0–7, lips 8 (upper) and 9 (lower),
/// units cm.
AccuracyOptions small_options() {
  AccuracyOptions o;
  o.narrow = {0, 3};
  o.skin = {0, 7};
  o.upper_lip_vertex = 8;
  o.lower_lip_vertex = 9;
  return o;
}

Vertices random_vertices(int count, std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vertices V(count, 3);
  for (int v = 0; v < count; ++v) V.row(v) << n(rng), n(rng), n(rng);
  return V;
}

TEST(AccuracyAccumulator, ZeroErrorWhenPredictionIsTheTruth) {
  std::mt19937 rng(5);
  const Vertices rest = random_vertices(10, rng);
  AccuracyAccumulator acc(rest, small_options());
  for (int f = 0; f < 4; ++f) {
    const Vertices truth = rest + 0.1 * random_vertices(10, rng);
    acc.add_frame(truth, truth);
  }
  const Accuracy a = acc.result("exact");
  EXPECT_EQ(a.frames, 4u);
  EXPECT_EQ(a.rel_rms_narrow, 0.0);
  EXPECT_EQ(a.rel_rms_skin, 0.0);
  EXPECT_EQ(a.p95_mm, 0.0);
  EXPECT_EQ(a.max_mm, 0.0);
  EXPECT_EQ(a.lip_gap_p50_mm, 0.0);
  EXPECT_EQ(a.lip_gap_p95_mm, 0.0);
}

TEST(AccuracyAccumulator, DoingNothingScoresOne) {
  std::mt19937 rng(6);
  const Vertices rest = random_vertices(10, rng);
  AccuracyAccumulator acc(rest, small_options());
  for (int f = 0; f < 5; ++f) acc.add_frame(rest, rest + 0.2 * random_vertices(10, rng));
  const Accuracy a = acc.result("nothing");
  EXPECT_DOUBLE_EQ(a.rel_rms_narrow, 1.0);
  EXPECT_DOUBLE_EQ(a.rel_rms_skin, 1.0);
}

TEST(AccuracyAccumulator, ConstantOffsetGivesKnownPercentilesAndRms) {
  std::mt19937 rng(7);
  const Vertices rest = random_vertices(10, rng);
  AccuracyAccumulator acc(rest, small_options());
  // Truth: every vertex moves by (0, 1, 0) cm; prediction: truth + (0.3, 0, 0.4) cm,
  // an error of 0.5 cm = 5 mm at every vertex; the lips keep their gap.
  const Eigen::RowVector3d motion(0.0, 1.0, 0.0);
  const Eigen::RowVector3d offset(0.3, 0.0, 0.4);
  const Vertices truth = rest.rowwise() + motion;
  const Vertices predicted = truth.rowwise() + offset;
  for (int f = 0; f < 3; ++f) acc.add_frame(predicted, truth);
  const Accuracy a = acc.result("offset");
  EXPECT_NEAR(a.rel_rms_narrow, 0.5, 1e-12);
  EXPECT_NEAR(a.rel_rms_skin, 0.5, 1e-12);
  EXPECT_NEAR(a.p95_mm, 5.0, 1e-12);
  EXPECT_NEAR(a.max_mm, 5.0, 1e-12);
  EXPECT_NEAR(a.lip_gap_p95_mm, 0.0, 1e-12);
}

TEST(AccuracyAccumulator, LipGapError) {
  Vertices rest = Vertices::Zero(10, 3);
  rest.row(8) << 0.0, 0.1, 0.0;   // upper lip
  rest.row(9) << 0.0, -0.1, 0.0;  // lower lip
  AccuracyAccumulator acc(rest, small_options());
  // Frame k: the true mouth opens to a gap of (0.2 + 0.1 k) cm, the prediction keeps it
  // at 0.2 cm: lip-gap errors 0, 1, 2, …, 19 mm.
  for (int k = 0; k < 20; ++k) {
    Vertices truth = rest;
    truth(9, 1) -= 0.1 * k;
    acc.add_frame(rest, truth);
  }
  const Accuracy a = acc.result("shut");
  // Nearest rank: p50 is the 10th of 20 values (9 mm), p95 the 19th (18 mm).
  EXPECT_NEAR(a.lip_gap_p50_mm, 9.0, 0.0005 + 1e-9);
  EXPECT_NEAR(a.lip_gap_p95_mm, 18.0, 0.0005 + 1e-9);
}

TEST(AccuracyAccumulator, EmptyAndInvalid) {
  const Vertices rest = Vertices::Zero(10, 3);
  const Accuracy empty = AccuracyAccumulator(rest, small_options()).result("none");
  EXPECT_TRUE(std::isnan(empty.rel_rms_narrow));
  EXPECT_TRUE(std::isnan(empty.p95_mm));
  EXPECT_TRUE(std::isnan(empty.max_mm));
  const nlohmann::json j = nlohmann::json::parse(empty.to_json());
  EXPECT_TRUE(j.at("rel_rms_narrow").is_null());

  AccuracyOptions bad = small_options();
  bad.skin = {0, 10};
  EXPECT_THROW(AccuracyAccumulator(rest, bad), InvalidInputError);
  bad = small_options();
  bad.upper_lip_vertex = 10;
  EXPECT_THROW(AccuracyAccumulator(rest, bad), InvalidInputError);
  bad = small_options();
  bad.millimetres_per_unit = 0.0;
  EXPECT_THROW(AccuracyAccumulator(rest, bad), InvalidInputError);
  AccuracyAccumulator acc(rest, small_options());
  EXPECT_THROW(acc.add_frame(Vertices::Zero(9, 3), rest), InvalidInputError);
  // The ICT defaults do not fit a 10-vertex mesh.
  EXPECT_THROW(AccuracyAccumulator{rest}, InvalidInputError);
}

TEST(Accuracy, ToJsonWritesEveryField) {
  Accuracy a;
  a.method = "rbf";
  a.frames = 12;
  a.rel_rms_narrow = 0.475;
  a.rel_rms_skin = 0.5;
  a.p95_mm = 3.25;
  a.max_mm = 9.5;
  a.lip_gap_p50_mm = 12.0;
  a.lip_gap_p95_mm = 32.0;
  const nlohmann::json j = nlohmann::json::parse(a.to_json());
  EXPECT_EQ(j.at("method"), "rbf");
  EXPECT_EQ(j.at("frames"), 12);
  EXPECT_EQ(j.at("rel_rms_narrow"), 0.475);
  EXPECT_EQ(j.at("rel_rms_skin"), 0.5);
  EXPECT_EQ(j.at("p95_mm"), 3.25);
  EXPECT_EQ(j.at("max_mm"), 9.5);
  EXPECT_EQ(j.at("lip_gap_p50_mm"), 12.0);
  EXPECT_EQ(j.at("lip_gap_p95_mm"), 32.0);
}

TEST(ErrorHistogram, PercentilesMatchASortWithinHalfABin) {
  std::mt19937 rng(11);
  std::lognormal_distribution<double> errors(0.0, 1.0);  // mm, a long right tail
  constexpr double kBin = 0.001;
  ErrorHistogram histogram(kBin, 100'000);
  std::vector<double> values;
  for (int i = 0; i < 50'000; ++i) {
    const double x = errors(rng);
    values.push_back(x);
    histogram.add(x);
  }
  std::sort(values.begin(), values.end());
  EXPECT_EQ(histogram.count(), values.size());
  EXPECT_EQ(histogram.min(), values.front());
  EXPECT_EQ(histogram.max(), values.back());
  for (const double p : {0.0, 0.01, 0.25, 0.5, 0.9, 0.95, 0.99, 1.0}) {
    const auto rank = std::max<std::size_t>(
        1, static_cast<std::size_t>(std::ceil(p * static_cast<double>(values.size()))));
    EXPECT_NEAR(histogram.percentile(p), values[rank - 1], kBin / 2 + 1e-12) << p;
  }
}

TEST(ErrorHistogram, OverflowReportsTheMaximumAndRejectsNaN) {
  ErrorHistogram histogram(0.1, 10);  // bins up to 1
  for (const double x : {0.05, 0.15, 5.0, 7.0}) histogram.add(x);
  histogram.add(std::nan(""));
  histogram.add(-1.0);
  EXPECT_EQ(histogram.count(), 4u);
  EXPECT_EQ(histogram.rejected_count(), 2u);
  EXPECT_NEAR(histogram.percentile(0.25), 0.05, 1e-12);
  EXPECT_NEAR(histogram.percentile(0.5), 0.15, 1e-12);
  EXPECT_EQ(histogram.percentile(0.75), 7.0);
  EXPECT_EQ(histogram.percentile(1.0), 7.0);
  EXPECT_THROW(histogram.percentile(1.5), InvalidInputError);
  EXPECT_THROW(ErrorHistogram(0.0, 10), InvalidInputError);
  EXPECT_TRUE(std::isnan(ErrorHistogram(0.1, 10).percentile(0.5)));
}

}  // namespace
}  // namespace facerelay
