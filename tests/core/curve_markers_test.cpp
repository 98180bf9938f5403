#include "core/curve_markers.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/face_kit.h"
#include "core/face_model.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "test_data.h"

namespace facerelay {
namespace {

/// The kit, its ict39 layout and actor, loaded once for every test here.
struct Kit {
  FaceModel model{test::ict_kit()};
  MarkerLayout layout = read_marker_layout(test::ict_kit() / "markers/ict39.json");
  Vertices actor = read_obj_vertices(test::ict_kit() / "identities/actor.obj");
};

const Kit& kit() {
  static const auto loaded = std::make_unique<Kit>();
  return *loaded;
}

/// Every frame of `take` through CurveMarkers equals synth() of the whole take, bit for
/// bit, lost frames included; returns the number of frames compared.
std::size_t expect_equal_to_synth(const Take& take, HeadMotion motion) {
  SynthOptions options;
  options.head_motion = motion;
  const SynthResult offline = synth(kit().model, kit().layout, kit().actor, take, options);
  const CurveMarkers live(kit().model, kit().layout, kit().actor, take.channel_names, motion);
  EXPECT_EQ(live.marker_names(), offline.markers.marker_names);
  EXPECT_EQ(live.pivot(), offline.pivot);
  const std::size_t M = live.marker_count();
  std::vector<double> weights;
  Vertices out;
  std::size_t lost = 0;
  for (std::size_t f = 0; f < take.frame_count(); ++f) {
    const std::span<const double> curves(take.channels.data() + f * take.channel_count(),
                                         take.channel_count());
    const bool is_valid = take.frame_valid[f] != 0 && live.frame(curves, weights, out);
    EXPECT_EQ(is_valid, offline.markers.frame_valid[f] != 0) << "frame " << f;
    if (!is_valid) {
      ++lost;
      continue;
    }
    for (std::size_t m = 0; m < M; ++m) {
      const Eigen::Vector3d& expected = offline.markers.positions[f * M + m];
      const Eigen::Vector3d got = out.row(static_cast<Eigen::Index>(m)).transpose();
      if (expected != got) {
        ADD_FAILURE() << "frame " << f << " marker " << m << ": " << got.transpose() << " vs "
                      << expected.transpose();
        return f;
      }
    }
  }
  EXPECT_EQ(lost, offline.lost_frames);
  return take.frame_count();
}

TEST(CurveMarkers, EqualsSynthOnAWholeTake) {
  const Take take = read_live_link_csv(test::data_path("takes/arkit/alex_rom_3.csv"));
  EXPECT_EQ(expect_equal_to_synth(take, HeadMotion::None), take.frame_count());
}

TEST(CurveMarkers, EqualsSynthOnATakeWithLostFrames) {
  const Take take = read_live_link_csv(test::data_path("takes/arkit/S88-001.csv"));
  std::size_t lost = 0;
  for (const auto v : take.frame_valid) lost += v == 0;
  ASSERT_GT(lost, 0u) << "S88-001 is the take with lost-tracking rows";
  EXPECT_EQ(expect_equal_to_synth(take, HeadMotion::Take), take.frame_count());
}

TEST(CurveMarkers, HeadCurvesTurnTheMarkersAsSynthDoes) {
  // The shipped takes recorded no head rotation: give a take some.
  Take take = read_live_link_csv(test::data_path("takes/arkit/facial.csv"));
  const int yaw = take.channel_index("HeadYaw");
  const int pitch = take.channel_index("HeadPitch");
  const int roll = take.channel_index("HeadRoll");
  ASSERT_GE(yaw, 0);
  const std::size_t C = take.channel_count();
  for (std::size_t f = 0; f < take.frame_count(); ++f) {
    const double t = take.timestamps_s[f];
    take.channels[f * C + static_cast<std::size_t>(yaw)] = 0.4 * std::sin(t);
    take.channels[f * C + static_cast<std::size_t>(pitch)] = 0.2 * std::cos(1.3 * t);
    take.channels[f * C + static_cast<std::size_t>(roll)] = -0.1 * std::sin(0.7 * t);
  }
  EXPECT_EQ(expect_equal_to_synth(take, HeadMotion::Take), take.frame_count());

  // And the rotation is really there: a frame with yaw differs from the still head.
  const CurveMarkers turning(kit().model, kit().layout, kit().actor, take.channel_names,
                             HeadMotion::Take);
  const CurveMarkers still(kit().model, kit().layout, kit().actor, take.channel_names,
                           HeadMotion::None);
  std::vector<double> weights;
  Vertices a, b;
  const std::size_t f = 30;
  const std::span<const double> curves(take.channels.data() + f * C, C);
  ASSERT_TRUE(turning.frame(curves, weights, a));
  ASSERT_TRUE(still.frame(curves, weights, b));
  EXPECT_GT((a - b).norm(), 0.1);
  // A rotation about the pivot keeps every marker's distance to it.
  for (Eigen::Index m = 0; m < a.rows(); ++m) {
    EXPECT_NEAR((a.row(m).transpose() - turning.pivot()).norm(),
                (b.row(m).transpose() - still.pivot()).norm(), 1e-9);
  }
}

TEST(CurveMarkers, NonFiniteDrivingCurveIsALostFrame) {
  const Take take = read_live_link_csv(test::data_path("takes/arkit/facial.csv"));
  const CurveMarkers live(kit().model, kit().layout, kit().actor, take.channel_names,
                          HeadMotion::None);
  std::vector<double> curves(
      take.channels.begin(),
      take.channels.begin() + static_cast<std::ptrdiff_t>(take.channel_count()));
  std::vector<double> weights;
  Vertices out;
  EXPECT_TRUE(live.frame(curves, weights, out));
  curves[static_cast<std::size_t>(take.channel_index("JawOpen"))] = std::nan("");
  EXPECT_FALSE(live.frame(curves, weights, out));
}

TEST(CurveMarkers, RefusesWhatItCannotUse) {
  const std::vector<std::string> no_arkit = {"Foo", "Bar"};
  EXPECT_THROW(CurveMarkers(kit().model, kit().layout, kit().actor, no_arkit, HeadMotion::None),
               InvalidInputError);
  const std::vector<std::string> no_head = {"JawOpen", "EyeBlinkLeft"};
  EXPECT_THROW(CurveMarkers(kit().model, kit().layout, kit().actor, no_head, HeadMotion::Take),
               InvalidInputError);
  EXPECT_THROW(CurveMarkers(kit().model, kit().layout, kit().actor, no_head, HeadMotion::Synthetic),
               InvalidInputError);
  const CurveMarkers live(kit().model, kit().layout, kit().actor, no_head, HeadMotion::None);
  std::vector<double> weights;
  Vertices out;
  const std::vector<double> three = {0.0, 0.0, 0.0};
  EXPECT_THROW(live.frame(three, weights, out), InvalidInputError);
}

}  // namespace
}  // namespace facerelay
