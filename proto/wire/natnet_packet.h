#pragma once
// NatNet packets (OptiTrack Motive's streaming protocol): bytes <-> structs, no sockets.
//
// Written from the descriptions of the vendor's own samples, read and compared (never
// copied): NaturalPoint's Python client of NatNet SDK 4.1 (NatNetClient.py, as published
// in the OptiTrack/optitrack-blender repository) and NaturalPoint's C++ PacketClient.cpp of
// NatNet SDK 3.0.1 (as ported to Linux in the b4be1/packet-client-linux repository). Where
// they agree this file follows both; where only one covers a version (4.x is only in the
// Python client), it follows that one.
//
// Every packet starts with a 4-byte header: uint16 message id, uint16 payload byte count,
// little-endian; the payload follows. Integers and floats are little-endian, strings are
// NUL-terminated. Message ids: NAT_CONNECT 0, NAT_SERVERINFO 1, NAT_REQUEST 2, NAT_RESPONSE 3,
// NAT_REQUEST_MODELDEF 4, NAT_MODELDEF 5, NAT_REQUEST_FRAMEOFDATA 6, NAT_FRAMEOFDATA 7,
// NAT_MESSAGESTRING 8, NAT_DISCONNECT 9, NAT_KEEPALIVE 10, NAT_UNRECOGNIZED_REQUEST 100.
//
// NAT_CONNECT payload (client -> server): 270 bytes, "Ping" at 0, the NatNet version the
// client asks for at 265..268 (major, minor, build, revision), zeros elsewhere, plus a
// trailing NUL (the byte count says 271).
//
// NAT_SERVERINFO payload (sServerDescription): char name[256], uint8 app version[4],
// uint8 NatNet version[4]; from 3.0 also uint64 high-resolution clock frequency (ticks/s),
// uint16 data port, uint8 is-multicast, uint8 multicast group[4].
//
// NAT_MODELDEF payload: int32 dataset count, then per dataset int32 type and (4.1 and
// later) int32 byte size of the dataset, then the dataset. Type 0, marker set: name,
// int32 marker count, that many marker names. Type 1, rigid body (3.x/4.x): name, int32 id,
// int32 parent id, float[3] offset, int32 marker count N, N float[3] marker offsets, N int32
// active labels, and from 4.0 N marker names. Type 2, skeleton: name, int32 id, int32 rigid
// body count, that many rigid bodies as type 1. Type 5, camera: name, float[3], float[4].
// Other types (force plate 3, device 4, asset 6) are skipped by their size in 4.1 and later;
// before 4.1 they end the decoding (the datasets before them are kept: `is_complete` false).
//
// NAT_FRAMEOFDATA payload, version v = major.minor (3.0 <= v < 5.0):
//   int32 frame number
//   marker sets: int32 count, [4.1+: int32 byte size], per set: name, int32 n, n float[3]
//   legacy "other" markers: int32 count, [4.1+: int32 byte size], count float[3]
//   rigid bodies: int32 count, [4.1+: size], per body: int32 id, float[3] position,
//     float[4] orientation, float mean error, int16 params (38 bytes)
//   skeletons: int32 count, [4.1+: size], per skeleton: int32 id, int32 n, n rigid bodies
//   [4.1+ assets: int32 count, int32 size, per asset: int32 id, int32 n, n rigid bodies,
//     int32 m, m asset markers (int32 id, float[3], float size, int16 params, float
//     residual: 26 bytes)]
//   labeled markers: int32 count, [4.1+: size], per marker (26 bytes): int32 id (model id
//     << 16 | marker id), float x, y, z (metres), float size (metres), int16 params
//     (0x01 occluded, 0x02 point-cloud solved, 0x04 model solved, 0x08 has model,
//     0x10 unlabeled, 0x20 active), float residual (metres)
//   force plates, then devices: int32 count, [4.1+: size], per item: int32 id, int32
//     channel count, per channel int32 n and n floats
//   uint32 timecode (hh << 24 | mm << 16 | ss << 8 | ff), uint32 timecode subframe
//   double timestamp (seconds since the server started)
//   uint64 camera mid-exposure, camera data received and transmit timestamps (ticks of the
//     server's high-resolution clock)
//   [4.0+: uint32 precision timestamp seconds, uint32 fraction — the Python client reads
//     them from major 4 on, though its comment names 4.1; this file follows its code]
//   int16 frame params (0x01 recording, 0x02 tracked models changed)
//   int32 end-of-data tag 0 (PacketClient reads it; a payload that ends before it is
//     accepted)
// In 4.1 and later each block's byte size must match what its items occupy; a mismatch is
// kWrongCount.
//
// Decoding never reads past the payload and never allocates more than the payload can
// hold: a count is checked against the bytes left (count × the smallest item) before any
// item is read.

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace facerelay::wire::natnet {

/// Message ids of the packet header.
enum class MessageId : std::uint16_t {
  kConnect = 0,
  kServerInfo = 1,
  kRequest = 2,
  kResponse = 3,
  kRequestModelDef = 4,
  kModelDef = 5,
  kRequestFrameOfData = 6,
  kFrameOfData = 7,
  kMessageString = 8,
  kDisconnect = 9,
  kKeepAlive = 10,
  kUnrecognizedRequest = 100,
};

/// The default ports and multicast group of Motive's streaming settings.
inline constexpr std::uint16_t kDefaultCommandPort = 1510;
inline constexpr std::uint16_t kDefaultDataPort = 1511;
inline constexpr const char* kDefaultMulticastGroup = "239.255.42.99";

/// A NatNet version, major.minor.build.revision.
struct Version {
  std::uint8_t major = 0;
  std::uint8_t minor = 0;
  std::uint8_t build = 0;
  std::uint8_t revision = 0;

  /// major.minor at least `major_at_least`.`minor_at_least`.
  bool is_at_least(std::uint8_t major_at_least, std::uint8_t minor_at_least) const {
    return major > major_at_least || (major == major_at_least && minor >= minor_at_least);
  }
  /// The versions this file decodes: 3.0 up to 4.x.
  bool is_supported() const { return major == 3 || major == 4; }
  friend bool operator==(const Version&, const Version&) = default;
};

/// "major.minor.build.revision".
std::string version_name(const Version& version);

/// Why bytes are not a packet (or not the packet expected).
enum class DecodeStatus {
  kOk,
  kShort,           ///< fewer than the 4 header bytes
  kTruncated,       ///< the header's byte count, or a field, runs past the datagram's end
  kWrongVersion,    ///< a NatNet version this decoder does not read (not 3.x or 4.x)
  kWrongCount,      ///< a negative or impossible count, or a 4.1 block size that disagrees
  kUnknownMessage,  ///< a message id other than the one expected
};

/// A short name of `status` ("truncated").
std::string_view decode_status_name(DecodeStatus status);

/// A datagram split into its header and payload.
struct Packet {
  MessageId id = MessageId::kConnect;
  std::string_view payload;  ///< into the datagram; the header's byte count long
};

/// The server's description (NAT_SERVERINFO).
struct ServerInfo {
  std::string application_name;  ///< at most 255 bytes on the wire
  std::array<std::uint8_t, 4> application_version{};
  Version natnet_version;
  std::uint64_t high_resolution_clock_frequency = 0;  ///< ticks per second
  std::uint16_t data_port = kDefaultDataPort;
  bool is_multicast = false;
  std::array<std::uint8_t, 4> multicast_group{239, 255, 42, 99};
};

/// A marker set of the model definitions: its name and its markers' names, in order.
struct MarkerSetDefinition {
  std::string name;
  std::vector<std::string> marker_names;
};

/// What a NAT_MODELDEF holds that this project uses.
struct ModelDefinitions {
  std::vector<MarkerSetDefinition> marker_sets;
  /// False when a dataset of a type this decoder cannot skip (before 4.1) ended the
  /// decoding; the marker sets before it are kept.
  bool is_complete = true;
};

/// One labeled marker of a frame.
struct LabeledMarker {
  std::int32_t id = 0;  ///< model id << 16 | marker id
  float x_m = 0.0f, y_m = 0.0f, z_m = 0.0f;
  float size_m = 0.0f;
  std::int16_t params = 0;  ///< 0x01 occluded, 0x02 point-cloud solved, 0x04 model solved...
  float residual_m = 0.0f;

  std::uint16_t model_id() const {
    return static_cast<std::uint16_t>(static_cast<std::uint32_t>(id) >> 16);
  }
  std::uint16_t marker_id() const {
    return static_cast<std::uint16_t>(static_cast<std::uint32_t>(id) & 0xffffu);
  }
  bool is_occluded() const { return (params & 0x01) != 0; }
};

/// What a NAT_FRAMEOFDATA holds that this project uses. The encoder writes the other
/// blocks (marker sets, legacy markers, rigid bodies, skeletons, assets, force plates,
/// devices) as given here or empty.
struct FrameOfData {
  std::int32_t frame_number = 0;
  /// Marker sets' positions (name, x y z per marker in metres), in the definitions' order.
  std::vector<std::pair<std::string, std::vector<float>>> marker_sets;
  std::vector<LabeledMarker> labeled_markers;
  std::uint32_t timecode = 0;
  std::uint32_t timecode_subframe = 0;
  double timestamp_s = 0.0;
  std::uint64_t camera_mid_exposure_ticks = 0;
  std::uint64_t camera_data_received_ticks = 0;
  std::uint64_t transmit_ticks = 0;
  std::uint32_t precision_timestamp_s = 0;         ///< 4.0 and later
  std::uint32_t precision_timestamp_fraction = 0;  ///< 4.0 and later
  std::int16_t params = 0;                         ///< 0x01 recording, 0x02 tracked models changed
};

/// The labeled-marker id of marker `marker_id` of model `model_id`.
inline std::int32_t labeled_marker_id(std::uint16_t model_id, std::uint16_t marker_id) {
  return static_cast<std::int32_t>((std::uint32_t{model_id} << 16) | marker_id);
}

// Decoding. Each returns kOk and fills `out`, or the first failure (`out` then unspecified).

/// Splits `datagram` into header and payload. Bytes after the payload are ignored.
DecodeStatus decode_packet(std::string_view datagram, Packet& out);
/// A NAT_SERVERINFO payload. A 2.x server's shorter description decodes too (its version
/// then fails `is_supported`).
DecodeStatus decode_server_info(std::string_view payload, ServerInfo& out);
/// A NAT_CONNECT payload: the version the client asks for.
DecodeStatus decode_connect(std::string_view payload, Version& requested);
/// A NAT_MODELDEF payload of a server speaking `version`.
DecodeStatus decode_model_definitions(std::string_view payload, const Version& version,
                                      ModelDefinitions& out);
/// A NAT_FRAMEOFDATA payload of a server speaking `version`. `out`'s vectors keep their
/// capacity, so a client that decodes into the same object allocates only while frames grow.
DecodeStatus decode_frame_of_data(std::string_view payload, const Version& version,
                                  FrameOfData& out);

// Encoding: whole datagrams (header and payload). A payload over 65535 bytes cannot be
// described by the header.
/// \throw std::length_error when the payload exceeds 65535 bytes.
std::string encode_connect(const Version& requested);
std::string encode_keep_alive();
std::string encode_request_model_definitions();
std::string encode_server_info(const ServerInfo& info);
std::string encode_model_definitions(const ModelDefinitions& definitions, const Version& version);
std::string encode_frame_of_data(const FrameOfData& frame, const Version& version);

}  // namespace facerelay::wire::natnet
