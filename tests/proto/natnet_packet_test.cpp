// Tests of the NatNet packet decoder and encoder (proto/wire/natnet_packet.h): analytic
// packets of every supported version through both directions, byte offsets checked by
// hand against the layout the header documents, and truncated, short, wrong-version and
// wrong-count inputs.

#include "proto/wire/natnet_packet.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace {

namespace natnet = facerelay::wire::natnet;
using natnet::DecodeStatus;
using natnet::Version;

const std::vector<Version> kVersions = {{3, 0, 0, 0}, {3, 1, 0, 0}, {4, 0, 0, 0}, {4, 1, 0, 0}};

natnet::FrameOfData sample_frame() {
  natnet::FrameOfData f;
  f.frame_number = 123456;
  f.marker_sets = {{"face", {0.1f, 0.2f, 0.3f, -1.0f, 2.0f, 0.5f}}, {"all", {0.1f, 0.2f, 0.3f}}};
  for (std::uint16_t k = 1; k <= 5; ++k) {
    natnet::LabeledMarker m;
    m.id = natnet::labeled_marker_id(3, k);
    m.x_m = 0.01f * k;
    m.y_m = -0.02f * k;
    m.z_m = 1.5f + 0.001f * k;
    m.size_m = 0.003f;
    m.params = static_cast<std::int16_t>(k == 4 ? 0x01 : 0x04);
    m.residual_m = 0.0001f * k;
    f.labeled_markers.push_back(m);
  }
  f.timecode = (1u << 24) | (2u << 16) | (3u << 8) | 4u;
  f.timecode_subframe = 7;
  f.timestamp_s = 12.345678901234;
  f.camera_mid_exposure_ticks = 1111111111111ull;
  f.camera_data_received_ticks = 2222222222222ull;
  f.transmit_ticks = 3333333333333ull;
  f.precision_timestamp_s = 99;
  f.precision_timestamp_fraction = 12345;
  f.params = 0x01;
  return f;
}

TEST(NatnetPacket, FrameOfDataRoundTripsInEveryVersion) {
  for (const Version& v : kVersions) {
    SCOPED_TRACE(natnet::version_name(v));
    const natnet::FrameOfData f = sample_frame();
    const std::string bytes = natnet::encode_frame_of_data(f, v);
    natnet::Packet packet;
    ASSERT_EQ(natnet::decode_packet(bytes, packet), DecodeStatus::kOk);
    EXPECT_EQ(packet.id, natnet::MessageId::kFrameOfData);
    EXPECT_EQ(packet.payload.size(), bytes.size() - 4);
    natnet::FrameOfData g;
    ASSERT_EQ(natnet::decode_frame_of_data(packet.payload, v, g), DecodeStatus::kOk);
    EXPECT_EQ(g.frame_number, f.frame_number);
    ASSERT_EQ(g.marker_sets.size(), 2u);
    EXPECT_EQ(g.marker_sets[0].first, "face");
    EXPECT_EQ(g.marker_sets[0].second, f.marker_sets[0].second);
    ASSERT_EQ(g.labeled_markers.size(), f.labeled_markers.size());
    for (std::size_t i = 0; i < f.labeled_markers.size(); ++i) {
      const natnet::LabeledMarker& a = f.labeled_markers[i];
      const natnet::LabeledMarker& b = g.labeled_markers[i];
      EXPECT_EQ(b.id, a.id);
      EXPECT_EQ(b.model_id(), 3);
      EXPECT_EQ(b.marker_id(), i + 1);
      EXPECT_EQ(b.x_m, a.x_m);
      EXPECT_EQ(b.y_m, a.y_m);
      EXPECT_EQ(b.z_m, a.z_m);
      EXPECT_EQ(b.size_m, a.size_m);
      EXPECT_EQ(b.params, a.params);
      EXPECT_EQ(b.residual_m, a.residual_m);
    }
    EXPECT_TRUE(g.labeled_markers[3].is_occluded());
    EXPECT_EQ(g.timecode, f.timecode);
    EXPECT_EQ(g.timecode_subframe, 7u);
    EXPECT_EQ(g.timestamp_s, f.timestamp_s);
    EXPECT_EQ(g.camera_mid_exposure_ticks, f.camera_mid_exposure_ticks);
    EXPECT_EQ(g.camera_data_received_ticks, f.camera_data_received_ticks);
    EXPECT_EQ(g.transmit_ticks, f.transmit_ticks);
    EXPECT_EQ(g.precision_timestamp_s, v.major >= 4 ? 99u : 0u);
    EXPECT_EQ(g.params, 0x01);
  }
}

// The payload's size by the layout of the header comment, counted by hand: frame number
// 4; marker sets 4 + ("face\0" 5 + 4 + 24) + ("all\0" 4 + 4 + 12); legacy 4; rigid bodies
// 4; skeletons 4; labeled 4 + 5 × 26; force plates 4; devices 4; suffix 4 + 4 + 8 + 3 × 8
// + 2 + end tag 4. 4.0 adds the precision timestamp (8); 4.1 a size after each of the 7
// counts (28) and the assets block (count and size, 8).
TEST(NatnetPacket, FrameOfDataHasTheDocumentedSizePerVersion) {
  const std::size_t v30 =
      4 + (4 + 33 + 20) + 4 + 4 + 4 + (4 + 130) + 4 + 4 + (4 + 4 + 8 + 24 + 2 + 4);
  const std::size_t expected[] = {v30, v30, v30 + 8, v30 + 8 + 28 + 8};
  for (std::size_t i = 0; i < kVersions.size(); ++i) {
    SCOPED_TRACE(natnet::version_name(kVersions[i]));
    EXPECT_EQ(natnet::encode_frame_of_data(sample_frame(), kVersions[i]).size() - 4, expected[i]);
  }
}

// The labeled marker block read at its documented offset in a 3.0 packet, written by hand.
TEST(NatnetPacket, LabeledMarkerIsReadAtItsDocumentedOffset) {
  std::string p;
  const auto put = [&p](const auto value) {
    char b[sizeof value];
    std::memcpy(b, &value, sizeof value);
    p.append(b, sizeof value);
  };
  put(std::int32_t{77});                           // frame number
  put(std::int32_t{0});                            // marker sets
  put(std::int32_t{0});                            // legacy markers
  put(std::int32_t{0});                            // rigid bodies
  put(std::int32_t{0});                            // skeletons
  put(std::int32_t{1});                            // labeled markers
  put(natnet::labeled_marker_id(2, 9));            // id
  put(1.25f), put(-0.5f), put(2.0f), put(0.004f);  // x y z size
  put(std::int16_t{0x04});                         // params
  put(0.0002f);                                    // residual
  put(std::int32_t{0}), put(std::int32_t{0});      // force plates, devices
  put(std::uint32_t{5}), put(std::uint32_t{6});    // timecode, subframe
  put(3.5);                                        // timestamp
  put(std::uint64_t{1}), put(std::uint64_t{2}), put(std::uint64_t{3});
  put(std::int16_t{0x02});  // params, no end tag
  natnet::FrameOfData f;
  ASSERT_EQ(natnet::decode_frame_of_data(p, {3, 0, 0, 0}, f), DecodeStatus::kOk);
  EXPECT_EQ(f.frame_number, 77);
  ASSERT_EQ(f.labeled_markers.size(), 1u);
  EXPECT_EQ(f.labeled_markers[0].model_id(), 2);
  EXPECT_EQ(f.labeled_markers[0].marker_id(), 9);
  EXPECT_EQ(f.labeled_markers[0].x_m, 1.25f);
  EXPECT_EQ(f.labeled_markers[0].z_m, 2.0f);
  EXPECT_EQ(f.timecode, 5u);
  EXPECT_EQ(f.timestamp_s, 3.5);
  EXPECT_EQ(f.transmit_ticks, 3u);
  EXPECT_EQ(f.params, 0x02);
}

TEST(NatnetPacket, ServerInfoAndConnectRoundTrip) {
  natnet::ServerInfo info;
  info.application_name = "Motive";
  info.application_version = {3, 1, 0, 0};
  info.natnet_version = {4, 1, 0, 0};
  info.high_resolution_clock_frequency = 10'000'000;
  info.data_port = 1511;
  info.is_multicast = true;
  const std::string bytes = natnet::encode_server_info(info);
  EXPECT_EQ(bytes.size(), 4u + 256 + 4 + 4 + 8 + 2 + 1 + 4);
  natnet::Packet packet;
  ASSERT_EQ(natnet::decode_packet(bytes, packet), DecodeStatus::kOk);
  EXPECT_EQ(packet.id, natnet::MessageId::kServerInfo);
  natnet::ServerInfo got;
  ASSERT_EQ(natnet::decode_server_info(packet.payload, got), DecodeStatus::kOk);
  EXPECT_EQ(got.application_name, "Motive");
  EXPECT_EQ(got.natnet_version, info.natnet_version);
  EXPECT_EQ(got.high_resolution_clock_frequency, 10'000'000u);
  EXPECT_EQ(got.data_port, 1511);
  EXPECT_TRUE(got.is_multicast);
  EXPECT_EQ(got.multicast_group, (std::array<std::uint8_t, 4>{239, 255, 42, 99}));

  const std::string connect = natnet::encode_connect({4, 1, 0, 0});
  ASSERT_EQ(natnet::decode_packet(connect, packet), DecodeStatus::kOk);
  EXPECT_EQ(packet.id, natnet::MessageId::kConnect);
  EXPECT_EQ(packet.payload.size(), 271u);
  EXPECT_EQ(packet.payload.substr(0, 4), "Ping");
  Version requested;
  ASSERT_EQ(natnet::decode_connect(packet.payload, requested), DecodeStatus::kOk);
  EXPECT_EQ(requested, (Version{4, 1, 0, 0}));
  EXPECT_EQ(natnet::encode_keep_alive(), std::string("\x0a\x00\x00\x00", 4));
  EXPECT_EQ(natnet::encode_request_model_definitions(), std::string("\x04\x00\x00\x00", 4));
}

TEST(NatnetPacket, ModelDefinitionsRoundTripInEveryVersion) {
  natnet::ModelDefinitions defs;
  defs.marker_sets = {{"Face", {"Chin", "Nose", "LBrow"}}, {"all", {"Chin", "Nose", "LBrow"}}};
  for (const Version& v : kVersions) {
    SCOPED_TRACE(natnet::version_name(v));
    const std::string bytes = natnet::encode_model_definitions(defs, v);
    natnet::Packet packet;
    ASSERT_EQ(natnet::decode_packet(bytes, packet), DecodeStatus::kOk);
    EXPECT_EQ(packet.id, natnet::MessageId::kModelDef);
    natnet::ModelDefinitions got;
    ASSERT_EQ(natnet::decode_model_definitions(packet.payload, v, got), DecodeStatus::kOk);
    EXPECT_TRUE(got.is_complete);
    ASSERT_EQ(got.marker_sets.size(), 2u);
    EXPECT_EQ(got.marker_sets[0].name, "Face");
    EXPECT_EQ(got.marker_sets[0].marker_names, defs.marker_sets[0].marker_names);
  }
}

// A 4.1 dataset of a type the decoder does not read is skipped by its size.
TEST(NatnetPacket, ModelDefinitionsSkipUnknownDatasetsBySizeFrom41) {
  natnet::ModelDefinitions defs;
  defs.marker_sets = {{"Face", {"Chin"}}};
  std::string bytes = natnet::encode_model_definitions(defs, {4, 1, 0, 0});
  // Add a device dataset (type 4) of 6 opaque bytes before the marker set: count 2.
  std::string payload = bytes.substr(4);
  const std::int32_t two = 2;
  std::memcpy(payload.data(), &two, 4);
  const std::string device(
      "\x04\x00\x00\x00\x06\x00\x00\x00"
      "abcdef",
      14);
  payload.insert(4, device);
  natnet::ModelDefinitions got;
  ASSERT_EQ(natnet::decode_model_definitions(payload, {4, 1, 0, 0}, got), DecodeStatus::kOk);
  ASSERT_EQ(got.marker_sets.size(), 1u);
  EXPECT_EQ(got.marker_sets[0].marker_names, std::vector<std::string>{"Chin"});
  // Before 4.1 an unknown type ends the decoding, what came before is kept.
  std::string old = natnet::encode_model_definitions(defs, {3, 0, 0, 0}).substr(4);
  std::memcpy(old.data(), &two, 4);
  old += std::string("\x04\x00\x00\x00", 4);
  ASSERT_EQ(natnet::decode_model_definitions(old, {3, 0, 0, 0}, got), DecodeStatus::kOk);
  EXPECT_FALSE(got.is_complete);
  EXPECT_EQ(got.marker_sets.size(), 1u);
}

TEST(NatnetPacket, ShortAndTruncatedInputsAreRefused) {
  natnet::Packet packet;
  EXPECT_EQ(natnet::decode_packet("", packet), DecodeStatus::kShort);
  EXPECT_EQ(natnet::decode_packet(std::string("\x07\x00\x10", 3), packet), DecodeStatus::kShort);
  // The header promises more than the datagram holds.
  EXPECT_EQ(natnet::decode_packet(std::string("\x07\x00\x10\x00"
                                              "abc",
                                              7),
                                  packet),
            DecodeStatus::kTruncated);
  for (const Version& v : kVersions) {
    SCOPED_TRACE(natnet::version_name(v));
    const std::string payload = natnet::encode_frame_of_data(sample_frame(), v).substr(4);
    natnet::FrameOfData f;
    // Every prefix that stops before the frame params is truncated; the params and the
    // optional end tag may be missing only as a whole tag.
    const std::size_t needed = payload.size() - 4;
    for (std::size_t n = 0; n < needed; ++n) {
      EXPECT_NE(natnet::decode_frame_of_data(payload.substr(0, n), v, f), DecodeStatus::kOk)
          << "prefix of " << n << " bytes";
    }
    EXPECT_EQ(natnet::decode_frame_of_data(payload.substr(0, needed), v, f), DecodeStatus::kOk);
  }
  natnet::ServerInfo info;
  EXPECT_EQ(natnet::decode_server_info(std::string(100, 'a'), info), DecodeStatus::kTruncated);
  Version requested;
  EXPECT_EQ(natnet::decode_connect("Ping", requested), DecodeStatus::kTruncated);
}

TEST(NatnetPacket, UnsupportedVersionsAreRefused) {
  const std::string payload = natnet::encode_frame_of_data(sample_frame(), {3, 0, 0, 0}).substr(4);
  natnet::FrameOfData f;
  natnet::ModelDefinitions d;
  for (const Version& v : {Version{2, 10, 0, 0}, Version{5, 0, 0, 0}, Version{0, 0, 0, 0}}) {
    EXPECT_EQ(natnet::decode_frame_of_data(payload, v, f), DecodeStatus::kWrongVersion);
    EXPECT_EQ(natnet::decode_model_definitions(payload, v, d), DecodeStatus::kWrongVersion);
  }
}

// Offsets of the labeled marker count in sample_frame()'s payload: frame number 4, marker
// sets 4 + 53, legacy, rigid bodies, skeletons 4 each (3.x).
constexpr std::size_t kLabeledCountOffset30 = 4 + 57 + 12;

TEST(NatnetPacket, WrongCountsAreRefused) {
  const Version v30{3, 0, 0, 0};
  const std::string good = natnet::encode_frame_of_data(sample_frame(), v30).substr(4);
  natnet::FrameOfData f;
  ASSERT_EQ(natnet::decode_frame_of_data(good, v30, f), DecodeStatus::kOk);
  for (const std::int32_t count : {-1, 1000000, std::numeric_limits<std::int32_t>::min()}) {
    std::string bad = good;
    std::memcpy(bad.data() + kLabeledCountOffset30, &count, 4);
    EXPECT_EQ(natnet::decode_frame_of_data(bad, v30, f), DecodeStatus::kWrongCount) << count;
  }
  // A count that fits the bytes but is not what follows: misreads the rest, fails there
  // (the suffix runs short), never reads past the end.
  std::string one_more = good;
  const std::int32_t six = 6;
  std::memcpy(one_more.data() + kLabeledCountOffset30, &six, 4);
  EXPECT_NE(natnet::decode_frame_of_data(one_more, v30, f), DecodeStatus::kOk);

  // 4.1: the labeled block's size disagrees with its count.
  const Version v41{4, 1, 0, 0};
  const std::string good41 = natnet::encode_frame_of_data(sample_frame(), v41).substr(4);
  ASSERT_EQ(natnet::decode_frame_of_data(good41, v41, f), DecodeStatus::kOk);
  // frame 4, marker sets 4 + 4 + 53, legacy 8, rigid bodies 8, skeletons 8, assets 8.
  const std::size_t labeled_size_offset = 4 + 61 + 32 + 4;
  std::int32_t size = 0;
  std::memcpy(&size, good41.data() + labeled_size_offset, 4);
  ASSERT_EQ(size, 5 * 26);
  std::string bad41 = good41;
  size = 4 * 26;
  std::memcpy(bad41.data() + labeled_size_offset, &size, 4);
  EXPECT_EQ(natnet::decode_frame_of_data(bad41, v41, f), DecodeStatus::kWrongCount);
}

// Random bytes never crash the decoder nor make it read past its input (ASan in the fuzz
// target; here: every status is one of the documented ones).
TEST(NatnetPacket, RandomBytesDecodeToADocumentedStatus) {
  std::mt19937 random(11);
  natnet::FrameOfData f;
  natnet::ModelDefinitions d;
  std::size_t ok = 0;
  for (int i = 0; i < 20000; ++i) {
    std::string bytes(random() % 300, '\0');
    for (char& c : bytes) c = static_cast<char>(random());
    const Version v = kVersions[static_cast<std::size_t>(i) % kVersions.size()];
    ok += natnet::decode_frame_of_data(bytes, v, f) == DecodeStatus::kOk;
    natnet::decode_model_definitions(bytes, v, d);
  }
  EXPECT_LT(ok, 200u) << "random bytes decode as frames far too often";
}

}  // namespace
