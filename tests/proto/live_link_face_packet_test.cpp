#include "proto/wire/live_link_face_packet.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "core/live_link_csv.h"
#include "core/take.h"
#include "test_data.h"

namespace facerelay::wire {
namespace {

std::span<const std::uint8_t> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

/// Row f of a Live Link Face CSV take as the app's datagram, curves matched by name.
LiveLinkFacePacket packet_of_row(const Take& take, std::size_t f) {
  LiveLinkFacePacket p;
  p.device_id = "7A1B2C3D-0000-4000-8000-0123456789AB";
  p.subject_name = "iPhone";
  const Timecode& tc = *take.timecodes[f];
  p.frame_number = ((tc.hours * 60 + tc.minutes) * 60 + tc.seconds) * tc.base_rate + tc.frames;
  p.subframe = static_cast<float>(tc.subframe);
  p.rate_numerator = tc.base_rate;
  p.rate_denominator = 1;
  const auto& names = live_link_face_curve_names();
  for (std::size_t i = 0; i < kLiveLinkFaceCurveCount; ++i) {
    const int c = take.channel_index(std::string(names[i]));
    EXPECT_GE(c, 0) << names[i];
    p.curves[i] = static_cast<float>(take.channel(f, static_cast<std::size_t>(c)));
  }
  return p;
}

void expect_same(const LiveLinkFacePacket& a, const LiveLinkFacePacket& b) {
  EXPECT_EQ(a.version, b.version);
  EXPECT_EQ(a.device_id, b.device_id);
  EXPECT_EQ(a.subject_name, b.subject_name);
  EXPECT_EQ(a.frame_number, b.frame_number);
  EXPECT_EQ(std::bit_cast<std::uint32_t>(a.subframe), std::bit_cast<std::uint32_t>(b.subframe));
  EXPECT_EQ(a.rate_numerator, b.rate_numerator);
  EXPECT_EQ(a.rate_denominator, b.rate_denominator);
  EXPECT_EQ(a.has_curves, b.has_curves);
  if (a.has_curves && b.has_curves) {
    for (std::size_t i = 0; i < kLiveLinkFaceCurveCount; ++i) {
      EXPECT_EQ(std::bit_cast<std::uint32_t>(a.curves[i]),
                std::bit_cast<std::uint32_t>(b.curves[i]))
          << live_link_face_curve_names()[i];
    }
  }
}

TEST(LiveLinkFacePacket, NamesAreTheCsvHeadersInUnrealsOrder) {
  const Take take = read_live_link_csv(test::data_path("takes/arkit/alex_rom_3.csv"));
  ASSERT_EQ(take.channel_count(), kLiveLinkFaceCurveCount);
  const auto& names = live_link_face_curve_names();
  std::size_t differing = 0;
  for (std::size_t i = 0; i < kLiveLinkFaceCurveCount; ++i) {
    EXPECT_GE(take.channel_index(std::string(names[i])), 0) << names[i];
    differing += take.channel_names[i] != names[i];
  }
  // JawLeft/JawRight and MouthLeft/MouthRight swap places in the CSV.
  EXPECT_EQ(differing, 4u);
  EXPECT_EQ(names[15], "JawLeft");
  EXPECT_EQ(names[22], "MouthRight");
  EXPECT_EQ(names[52], "HeadYaw");
  EXPECT_EQ(names[60], "RightEyeRoll");
}

TEST(LiveLinkFacePacket, LayoutIsBigEndianAsPublished) {
  LiveLinkFacePacket p;
  p.device_id = "ab";
  p.subject_name = "c";
  p.frame_number = 0x01020304;
  p.subframe = 0.5f;  // 0x3F000000
  p.rate_numerator = 60;
  p.rate_denominator = 1;
  p.curves.fill(0.0f);
  p.curves[0] = 1.0f;    // 0x3F800000
  p.curves[60] = -2.0f;  // 0xC0000000
  std::string out;
  encode_live_link_face(p, out);
  ASSERT_EQ(out.size(), 1u + 4 + 2 + 4 + 1 + 16 + 1 + 4 * 61);
  const std::vector<std::uint8_t> head = {6,   0,  0, 0, 2, 'a',  'b', 0,    0,    0, 1,
                                          'c', 1,  2, 3, 4, 0x3F, 0,   0,    0,    0, 0,
                                          0,   60, 0, 0, 0, 1,    61,  0x3F, 0x80, 0, 0};
  const auto b = bytes_of(out);
  ASSERT_GE(b.size(), head.size());
  EXPECT_EQ(
      std::vector<std::uint8_t>(b.begin(), b.begin() + static_cast<std::ptrdiff_t>(head.size())),
      head);
  EXPECT_EQ(std::vector<std::uint8_t>(b.end() - 4, b.end()),
            (std::vector<std::uint8_t>{0xC0, 0, 0, 0}));
  LiveLinkFacePacket back;
  ASSERT_EQ(decode_live_link_face(b, back), LiveLinkFaceStatus::kOk);
  expect_same(p, back);
}

TEST(LiveLinkFacePacket, ReadsTheBytesPyLiveLinkFaceWrites) {
  // PyLiveLinkFace packs the version as '<I' 6 and then "$" + a 36-character UUID: the
  // same bytes as uint8 6 and an int32 BE length 36 ('$' = 0x24).
  std::string bytes = {6, 0, 0, 0};
  bytes += "$00000000-1111-2222-3333-444444444444";
  const std::string name = "Python_LiveLinkFace";
  bytes += std::string{0, 0, 0, static_cast<char>(name.size())} + name;
  bytes += std::string(16, '\0');
  bytes[bytes.size() - 5] = 60;  // rate numerator 60 (its lowest byte)
  bytes[bytes.size() - 1] = 1;   // rate denominator 1
  bytes.push_back(61);
  bytes += std::string(4 * 61, '\0');
  LiveLinkFacePacket p;
  ASSERT_EQ(decode_live_link_face(bytes_of(bytes), p), LiveLinkFaceStatus::kOk);
  EXPECT_EQ(p.device_id, "00000000-1111-2222-3333-444444444444");
  EXPECT_EQ(p.subject_name, name);
  EXPECT_EQ(p.rate_numerator, 60);
  EXPECT_EQ(p.rate_denominator, 1);
  EXPECT_TRUE(p.has_curves);
}

TEST(LiveLinkFacePacket, RoundTripsRealRowsOfEveryTake) {
  for (const char* file : {"alex_rom_3.csv", "S88-001.csv", "MySlate_3_iPhone_60hz.csv"}) {
    SCOPED_TRACE(file);
    const Take take = read_live_link_csv(test::data_path(std::string("takes/arkit/") + file));
    std::size_t checked = 0;
    std::string out;
    LiveLinkFacePacket back;
    for (std::size_t f = 0; f < take.frame_count(); f += 7) {
      LiveLinkFacePacket p = packet_of_row(take, f);
      p.has_curves = take.frame_valid[f] != 0;
      out.clear();
      encode_live_link_face(p, out);
      // The app's full datagram with a 36-byte UUID and a 6-byte name is 1 + 40 + 10 +
      // 16 + 1 + 244 bytes; a header-only one 67.
      EXPECT_EQ(out.size(), p.has_curves ? 312u : 67u);
      ASSERT_EQ(decode_live_link_face(bytes_of(out), back), LiveLinkFaceStatus::kOk) << f;
      expect_same(p, back);
      if (p.has_curves) {
        // The curves are the CSV's values to float precision.
        const int jaw = take.channel_index("JawOpen");
        EXPECT_NEAR(back.curves[17], take.channel(f, static_cast<std::size_t>(jaw)), 1e-7);
      }
      ++checked;
    }
    EXPECT_GT(checked, 40u);
  }
}

TEST(LiveLinkFacePacket, EachBadDatagramHasItsStatus) {
  const Take take = read_live_link_csv(test::data_path("takes/arkit/facial.csv"));
  const LiveLinkFacePacket good = packet_of_row(take, 10);
  std::string bytes;
  encode_live_link_face(good, bytes);
  LiveLinkFacePacket p;
  const auto status = [&](const std::string& b) { return decode_live_link_face(bytes_of(b), p); };

  EXPECT_EQ(status(""), LiveLinkFaceStatus::kShort);
  EXPECT_EQ(status(bytes.substr(0, kLiveLinkFaceMinBytes - 1)), LiveLinkFaceStatus::kShort);
  std::string version = bytes;
  version[0] = 5;
  EXPECT_EQ(status(version), LiveLinkFaceStatus::kWrongVersion);
  // Cut inside the curves, inside the frame time, inside a string.
  EXPECT_EQ(status(bytes.substr(0, bytes.size() - 1)), LiveLinkFaceStatus::kTruncated);
  EXPECT_EQ(status(bytes.substr(0, 1 + 40 + 10 + 8)), LiveLinkFaceStatus::kTruncated);
  EXPECT_EQ(status(bytes.substr(0, 30)), LiveLinkFaceStatus::kTruncated);
  EXPECT_EQ(status(bytes + "x"), LiveLinkFaceStatus::kTruncated);
  std::string huge_string = bytes;
  huge_string[1] = 0x7f;  // device id length 2^31 - ...
  EXPECT_EQ(status(huge_string), LiveLinkFaceStatus::kTruncated);
  std::string negative = bytes;
  negative[1] = static_cast<char>(0xff);
  EXPECT_EQ(status(negative), LiveLinkFaceStatus::kTruncated);
  const std::size_t count_at = 1 + 40 + 10 + 16;
  std::string count = bytes;
  count[count_at] = 52;
  EXPECT_EQ(status(count), LiveLinkFaceStatus::kWrongCount);

  LiveLinkFacePacket nan = good;
  nan.curves[17] = std::numeric_limits<float>::quiet_NaN();
  std::string nan_bytes;
  encode_live_link_face(nan, nan_bytes);
  EXPECT_EQ(status(nan_bytes), LiveLinkFaceStatus::kNonFinite);
  LiveLinkFacePacket infinite = good;
  infinite.subframe = std::numeric_limits<float>::infinity();
  std::string inf_bytes;
  encode_live_link_face(infinite, inf_bytes);
  EXPECT_EQ(status(inf_bytes), LiveLinkFaceStatus::kNonFinite);
  LiveLinkFacePacket zero_rate = good;
  zero_rate.rate_denominator = 0;
  std::string zero_bytes;
  encode_live_link_face(zero_rate, zero_bytes);
  EXPECT_EQ(status(zero_bytes), LiveLinkFaceStatus::kNonFinite);

  EXPECT_EQ(status(bytes), LiveLinkFaceStatus::kOk);
  EXPECT_EQ(live_link_face_status_name(LiveLinkFaceStatus::kWrongCount), "wrong_count");
}

TEST(LiveLinkFacePacket, HeaderOnlyDatagramHasNoCurves) {
  LiveLinkFacePacket p;
  p.device_id = "d";
  p.subject_name = "s";
  p.has_curves = false;
  std::string out;
  encode_live_link_face(p, out);
  EXPECT_EQ(out.size(), kLiveLinkFaceMinBytes + 2);
  LiveLinkFacePacket back;
  ASSERT_EQ(decode_live_link_face(bytes_of(out), back), LiveLinkFaceStatus::kOk);
  EXPECT_FALSE(back.has_curves);
}

TEST(LiveLinkFacePacket, EncoderRefusesTooLongStrings) {
  LiveLinkFacePacket p;
  p.device_id.assign(kLiveLinkFaceMaxStringBytes + 1, 'x');
  std::string out;
  EXPECT_THROW(encode_live_link_face(p, out), std::invalid_argument);
  EXPECT_TRUE(out.empty()) << "a refused packet appends nothing";
  p.device_id.assign(kLiveLinkFaceMaxStringBytes, 'x');
  p.subject_name.assign(kLiveLinkFaceMaxStringBytes, 'y');
  encode_live_link_face(p, out);
  EXPECT_EQ(out.size(), kLiveLinkFaceMaxBytes);
  LiveLinkFacePacket back;
  EXPECT_EQ(decode_live_link_face(bytes_of(out), back), LiveLinkFaceStatus::kOk);
}

}  // namespace
}  // namespace facerelay::wire
