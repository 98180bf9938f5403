#include "core/gap_fill.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "allocation_counter.h"
#include "core/errors.h"
#include "core/head_stabilization.h"
#include "core/marker_layout.h"
#include "core/trc.h"
#include "test_data.h"

namespace facerelay {
namespace {

// A 5 × 4 grid of markers, 2 units apart, slightly curved like a face.
std::vector<Eigen::Vector3d> grid_neutral() {
  std::vector<Eigen::Vector3d> p;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 5; ++c) {
      const double x = 2.0 * c - 4.0, y = 2.0 * r - 3.0;
      p.emplace_back(x, y, 10.0 - 0.05 * (x * x + y * y));
    }
  }
  return p;
}

// The grid's key mesh: two triangles per cell.
Triangles grid_triangles() {
  Triangles F(24, 3);
  int t = 0;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) {
      const int a = r * 5 + c, b = a + 1, d = a + 5, e = d + 1;
      F.row(t++) << a, b, e;
      F.row(t++) << a, e, d;
    }
  }
  return F;
}

std::vector<Eigen::Vector3d> translated(const std::vector<Eigen::Vector3d>& p,
                                        const Eigen::Vector3d& t) {
  std::vector<Eigen::Vector3d> q;
  for (const auto& x : p) q.push_back(x + t);
  return q;
}

const double kNaN = std::numeric_limits<double>::quiet_NaN();

TEST(GapFiller, FillsMissingMarkerOfTranslatedFrameExactly) {
  const auto neutral = grid_neutral();
  const Eigen::Vector3d t(0.7, -1.3, 0.25);
  for (const bool use_key_mesh : {false, true}) {
    const GapFiller filler =
        use_key_mesh ? GapFiller(neutral, grid_triangles()) : GapFiller(neutral);
    auto frame = translated(neutral, t);
    std::vector<std::uint8_t> validity(neutral.size(), 1);
    validity[7] = 0;
    frame[7] = Eigen::Vector3d(100.0, 100.0, 100.0);  // garbage under an invalid flag
    GapFiller f = filler;
    EXPECT_EQ(f.fill(frame, validity), 1u);
    EXPECT_LT((frame[7] - (neutral[7] + t)).norm(), 1e-12) << "key mesh " << use_key_mesh;
    EXPECT_EQ(f.filled()[7], 1);
    EXPECT_EQ(f.neutral_fallback_count(), 0u);
    for (std::size_t m = 0; m < neutral.size(); ++m) {
      if (m == 7) continue;
      EXPECT_EQ(frame[m], neutral[m] + t) << "valid marker " << m << " changed";
    }
  }
}

TEST(GapFiller, InverseDistanceWeightsOfNearestRing) {
  // Three markers on a line: 1 is missing, 0 is 1 away and 2 is 3 away.
  const std::vector<Eigen::Vector3d> neutral{{0, 0, 0}, {1, 0, 0}, {4, 0, 0}};
  GapFiller filler(neutral, GapFillOptions{.neighbours_per_ring = 2, .ring_count = 1});
  std::vector<Eigen::Vector3d> frame{{0, 1, 0}, {kNaN, 0, 0}, {4, 0, 1}};
  EXPECT_EQ(filler.fill(frame), 1u);
  // motion = (1·(0,1,0) + 1/3·(0,0,1)) / (1 + 1/3)
  EXPECT_LT((frame[1] - Eigen::Vector3d(1.0, 0.75, 0.25)).norm(), 1e-14);
}

TEST(GapFiller, NonFiniteCoordinateIsMissing) {
  const auto neutral = grid_neutral();
  GapFiller filler(neutral);
  const Eigen::Vector3d t(-0.4, 0.1, 0.9);
  auto frame = translated(neutral, t);
  frame[3].y() = kNaN;
  frame[12].z() = std::numeric_limits<double>::infinity();
  const std::vector<std::uint8_t> validity(neutral.size(), 1);  // flags all say valid
  EXPECT_EQ(filler.fill(frame, validity), 2u);
  EXPECT_LT((frame[3] - (neutral[3] + t)).norm(), 1e-12);
  EXPECT_LT((frame[12] - (neutral[12] + t)).norm(), 1e-12);
  for (const auto& p : frame) EXPECT_TRUE(std::isfinite(p.squaredNorm()));
}

TEST(GapFiller, FallsBackToWiderRingsThenNeutral) {
  const auto neutral = grid_neutral();
  GapFiller filler(neutral, grid_triangles(),
                   GapFillOptions{.neighbours_per_ring = 4, .ring_count = 2});
  const Eigen::Vector3d t(0.0, 0.5, 0.0);
  auto frame = translated(neutral, t);
  // Marker 0 (a corner) and its whole one-ring (1, 5, 6) missing: filled from ring 2.
  std::vector<std::uint8_t> validity(neutral.size(), 1);
  for (const int m : {0, 1, 5, 6}) validity[m] = 0;
  EXPECT_EQ(filler.fill(frame, validity), 4u);
  EXPECT_EQ(filler.neutral_fallback_count(), 0u);
  EXPECT_LT((frame[0] - (neutral[0] + t)).norm(), 1e-12);

  // Marker 0 and everything within two key edges missing: back to the neutral.
  frame = translated(neutral, t);
  std::fill(validity.begin(), validity.end(), 1);
  for (const int m : {0, 1, 2, 5, 6, 7, 10, 11, 12}) validity[m] = 0;
  EXPECT_EQ(filler.fill(frame, validity), 9u);
  EXPECT_EQ(frame[0], neutral[0]);
  EXPECT_GE(filler.neutral_fallback_count(), 1u);
}

TEST(GapFiller, AllMissingGivesNeutral) {
  const auto neutral = grid_neutral();
  GapFiller filler(neutral);
  std::vector<Eigen::Vector3d> frame(neutral.size(), Eigen::Vector3d::Constant(kNaN));
  const std::vector<std::uint8_t> validity(neutral.size(), 0);
  EXPECT_EQ(filler.fill(frame, validity), neutral.size());
  EXPECT_EQ(filler.neutral_fallback_count(), neutral.size());
  for (std::size_t m = 0; m < neutral.size(); ++m) EXPECT_EQ(frame[m], neutral[m]);
}

TEST(GapFiller, FillCountAndMaskMatchTheDrops) {
  const auto neutral = grid_neutral();
  GapFiller filler(neutral);
  std::mt19937 rng(4);
  std::bernoulli_distribution drop(0.3);
  for (int trial = 0; trial < 20; ++trial) {
    auto frame = translated(neutral, Eigen::Vector3d(0.1 * trial, 0, 0));
    std::vector<std::uint8_t> validity(neutral.size(), 1);
    std::size_t dropped = 0;
    for (std::size_t m = 0; m < neutral.size(); ++m) {
      if (!drop(rng)) continue;
      ++dropped;
      if (m % 2 == 0)
        validity[m] = 0;
      else
        frame[m].x() = kNaN;
    }
    EXPECT_EQ(filler.fill(frame, validity), dropped);
    std::size_t mask_count = 0;
    for (const auto f : filler.filled()) mask_count += f;
    EXPECT_EQ(mask_count, dropped);
  }
}

TEST(GapFiller, FilledMarkersDoNotFeedOthers) {
  // Order independence: a frame and its marker-reversed copy fill identically.
  const auto neutral = grid_neutral();
  std::vector<Eigen::Vector3d> reversed_neutral(neutral.rbegin(), neutral.rend());
  GapFiller forward(neutral), backward(reversed_neutral);
  std::mt19937 rng(8);
  std::normal_distribution<double> g(0.0, 0.3);
  std::vector<Eigen::Vector3d> frame;
  for (const auto& p : neutral) frame.push_back(p + Eigen::Vector3d(g(rng), g(rng), g(rng)));
  std::vector<std::uint8_t> validity(neutral.size(), 1);
  validity[6] = validity[7] = validity[11] = 0;
  std::vector<Eigen::Vector3d> reversed_frame(frame.rbegin(), frame.rend());
  std::vector<std::uint8_t> reversed_validity(validity.rbegin(), validity.rend());
  forward.fill(frame, validity);
  backward.fill(reversed_frame, reversed_validity);
  for (std::size_t m = 0; m < neutral.size(); ++m) {
    EXPECT_LT((frame[m] - reversed_frame[neutral.size() - 1 - m]).norm(), 1e-12);
  }
}

TEST(GapFiller, NoAllocationAndRepeatable) {
  const auto neutral = grid_neutral();
  GapFiller filler(neutral, grid_triangles());
  std::vector<std::uint8_t> validity(neutral.size(), 1);
  validity[2] = validity[9] = 0;
  const auto input = translated(neutral, Eigen::Vector3d(0.3, 0.2, 0.1));
  auto first = input, second = input;
  const std::uint8_t* mask_data = filler.filled().data();
  const std::size_t mask_capacity = filler.filled().capacity();
  {
    test::AllocationCounter counter;
    filler.fill(first, validity);
    filler.fill(second, validity);
    EXPECT_EQ(counter.count(), 0u);
  }
  EXPECT_EQ(first, second);
  EXPECT_EQ(filler.filled().data(), mask_data);
  EXPECT_EQ(filler.filled().capacity(), mask_capacity);
}

TEST(GapFiller, AllocationCounterCounts) {
  // The no-allocation test above can fail: the counter sees the one-off's allocations.
  const auto neutral = grid_neutral();
  auto frame = neutral;
  test::AllocationCounter counter;
  gap_fill(neutral, frame);
  EXPECT_GT(counter.count(), 0u);
}

TEST(GapFiller, OneOffMatchesFiller) {
  const auto neutral = grid_neutral();
  auto a = translated(neutral, Eigen::Vector3d(1, 2, 3));
  a[4].x() = kNaN;
  auto b = a;
  EXPECT_EQ(gap_fill(neutral, a), 1u);
  GapFiller(neutral).fill(b);
  EXPECT_EQ(a, b);
}

TEST(GapFiller, RejectsBrokenInput) {
  auto neutral = grid_neutral();
  GapFiller filler(neutral);
  std::vector<Eigen::Vector3d> short_frame(neutral.size() - 1);
  EXPECT_THROW(filler.fill(short_frame), InvalidInputError);
  auto frame = neutral;
  const std::vector<std::uint8_t> short_validity(3, 1);
  EXPECT_THROW(filler.fill(frame, short_validity), InvalidInputError);
  Triangles bad(1, 3);
  bad << 0, 1, 99;
  EXPECT_THROW(GapFiller(neutral, bad), InvalidInputError);
  EXPECT_THROW(GapFiller(neutral, GapFillOptions{.neighbours_per_ring = 0}), InvalidInputError);
  neutral[0].x() = kNaN;
  EXPECT_THROW(GapFiller{neutral}, InvalidInputError);
}

// A real optical take (AnimFace jaw, in the head frame): every non-rigid marker of every
// 4th frame dropped in turn and filled from its neighbours, against holding it at the
// neutral (frame 0). Measured: fill error 1.7 mm mean, 4.5 mm p95; holding 2.7 mm mean,
// 9.1 mm p95.
TEST(GapFiller, OpticalTakeBeatsHoldingNeutral) {
  const Take take = read_trc(test::data_path("takes/optical/animface_jaw.trc"));
  const MarkerLayout layout = read_marker_layout(test::ict_kit() / "markers/animface41.json");
  std::vector<int> rigid;
  for (const auto& name : layout.rigid) rigid.push_back(take.marker_index(name));
  const std::size_t M = take.marker_count();
  const std::vector<Eigen::Vector3d> neutral(take.positions.begin(),
                                             take.positions.begin() + static_cast<long>(M));
  HeadStabilizer stabilizer(neutral, rigid);
  GapFiller filler(neutral);
  std::vector<Eigen::Vector3d> head(M), work(M);
  std::vector<std::uint8_t> validity(M);
  double fill_error = 0.0, hold_error = 0.0;
  for (std::size_t f = 0; f < take.frame_count(); f += 4) {
    const std::span<const Eigen::Vector3d> x(take.positions.data() + f * M, M);
    const std::span<const std::uint8_t> valid(take.valid.data() + f * M, M);
    stabilizer.stabilize(x, valid);
    stabilizer.to_head_frame(x, head);
    for (std::size_t m = 0; m < M; ++m) {
      if (valid[m] == 0 ||
          std::find(rigid.begin(), rigid.end(), static_cast<int>(m)) != rigid.end()) {
        continue;
      }
      work = head;
      std::copy(valid.begin(), valid.end(), validity.begin());
      validity[m] = 0;
      ASSERT_EQ(filler.fill(work, validity), 1u);
      fill_error += (work[m] - head[m]).norm();
      hold_error += (neutral[m] - head[m]).norm();
    }
  }
  EXPECT_GT(hold_error, 0.0);
  EXPECT_LT(fill_error, 0.75 * hold_error);
}

}  // namespace
}  // namespace facerelay
