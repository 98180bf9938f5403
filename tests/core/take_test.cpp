#include "core/take.h"

#include <gtest/gtest.h>

#include <limits>

#include "core/errors.h"

namespace facerelay {
namespace {

Take two_marker_take(std::size_t frames) {
  Take t;
  t.rate_hz = 60.0;
  t.marker_names = {"A", "B"};
  for (std::size_t f = 0; f < frames; ++f) {
    t.timestamps_s.push_back(static_cast<double>(f) / t.rate_hz);
    t.timecodes.emplace_back();
    t.frame_valid.push_back(1);
    t.positions.emplace_back(1.0 * f, 0.0, 0.0);
    t.positions.emplace_back(0.0, 1.0 * f, 0.0);
    t.valid.push_back(1);
    t.valid.push_back(f % 2 == 0 ? 1 : 0);
  }
  return t;
}

TEST(Take, AccessorsIndexFrameMajor) {
  const Take t = two_marker_take(4);
  EXPECT_NO_THROW(t.check());
  EXPECT_EQ(t.frame_count(), 4u);
  EXPECT_EQ(t.position(3, 1).y(), 3.0);
  EXPECT_TRUE(t.is_valid(2, 1));
  EXPECT_FALSE(t.is_valid(3, 1));
  EXPECT_EQ(t.marker_index("B"), 1);
  EXPECT_EQ(t.marker_index("C"), -1);
}

TEST(Take, LostFrameInvalidatesEveryMarker) {
  Take t = two_marker_take(2);
  t.frame_valid[0] = 0;
  EXPECT_FALSE(t.is_valid(0, 0));
  EXPECT_TRUE(t.is_valid(1, 0));
}

TEST(Take, CheckRejectsInconsistentSizesAndNames) {
  Take t = two_marker_take(3);
  t.positions.pop_back();
  EXPECT_THROW(t.check(), InvalidInputError);
  t = two_marker_take(3);
  t.marker_names[1] = "A";
  EXPECT_THROW(t.check(), InvalidInputError);
  t = two_marker_take(3);
  t.rate_hz = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(t.check(), InvalidInputError);
}

TEST(Take, ConvertUnitsScalesEveryPosition) {
  Take t = two_marker_take(3);
  t.units = Units::Millimetres;
  convert_units(t, Units::Centimetres);
  EXPECT_EQ(t.units, Units::Centimetres);
  EXPECT_DOUBLE_EQ(t.position(2, 0).x(), 0.2);
  EXPECT_DOUBLE_EQ(t.position(2, 1).y(), 0.2);  // an invalid sample is scaled too
  convert_units(t, Units::Metres);
  EXPECT_EQ(t.units, Units::Metres);
  EXPECT_DOUBLE_EQ(t.position(2, 0).x(), 0.002);
  const Take before = t;
  convert_units(t, Units::Metres);
  EXPECT_EQ(t.positions, before.positions);
}

TEST(Timecode, SecondsOfDayCountsFramesOnItsBase) {
  const Timecode tc{13, 13, 4, 31, 0.652, 60};
  EXPECT_NEAR(tc.seconds_of_day(), 13 * 3600 + 13 * 60 + 4 + 31.652 / 60.0, 1e-9);
}

}  // namespace
}  // namespace facerelay
