#include "proto/wire/live_link_face_packet.h"

#include <bit>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace facerelay::wire {

namespace {

/// Reads big-endian fields from a byte span; a read past the end sets `is_overflow` and
/// yields zero, so a decoder checks once per group of fields.
class BigEndianReader {
 public:
  explicit BigEndianReader(std::span<const std::uint8_t> bytes) : bytes_(bytes) {}

  std::size_t remaining() const { return bytes_.size() - offset_; }
  bool is_overflow() const { return is_overflow_; }

  std::uint8_t u8() {
    if (!take(1)) return 0;
    return bytes_[offset_ - 1];
  }
  std::uint32_t u32() {
    if (!take(4)) return 0;
    const std::uint8_t* p = bytes_.data() + offset_ - 4;
    return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) |
           std::uint32_t{p[3]};
  }
  std::int32_t i32() { return static_cast<std::int32_t>(u32()); }
  float f32() { return std::bit_cast<float>(u32()); }

  /// An int32 byte count then that many bytes; false (and nothing read into `out`) when
  /// the count is negative, above `max_bytes` or past the end.
  bool string(std::size_t max_bytes, std::string& out) {
    const std::int32_t length = i32();
    if (is_overflow_ || length < 0 || static_cast<std::size_t>(length) > max_bytes ||
        !take(static_cast<std::size_t>(length))) {
      is_overflow_ = true;
      return false;
    }
    out.assign(reinterpret_cast<const char*>(bytes_.data() + offset_ - length),
               static_cast<std::size_t>(length));
    return true;
  }

 private:
  bool take(std::size_t n) {
    if (is_overflow_ || remaining() < n) {
      is_overflow_ = true;
      return false;
    }
    offset_ += n;
    return true;
  }

  std::span<const std::uint8_t> bytes_;
  std::size_t offset_ = 0;
  bool is_overflow_ = false;
};

void put_u32(std::uint32_t value, std::string& out) {
  out.push_back(static_cast<char>(value >> 24));
  out.push_back(static_cast<char>(value >> 16));
  out.push_back(static_cast<char>(value >> 8));
  out.push_back(static_cast<char>(value));
}

void check_length(const std::string& value, const char* what) {
  if (value.size() > kLiveLinkFaceMaxStringBytes) {
    throw std::invalid_argument(std::string("encode_live_link_face: the ") + what + " has " +
                                std::to_string(value.size()) + " bytes, more than " +
                                std::to_string(kLiveLinkFaceMaxStringBytes));
  }
}

void put_string(const std::string& value, std::string& out) {
  put_u32(static_cast<std::uint32_t>(value.size()), out);
  out += value;
}

}  // namespace

const std::array<std::string_view, kLiveLinkFaceCurveCount>& live_link_face_curve_names() {
  static const std::array<std::string_view, kLiveLinkFaceCurveCount> names = {
      "EyeBlinkLeft",
      "EyeLookDownLeft",
      "EyeLookInLeft",
      "EyeLookOutLeft",
      "EyeLookUpLeft",
      "EyeSquintLeft",
      "EyeWideLeft",
      "EyeBlinkRight",
      "EyeLookDownRight",
      "EyeLookInRight",
      "EyeLookOutRight",
      "EyeLookUpRight",
      "EyeSquintRight",
      "EyeWideRight",
      "JawForward",
      "JawLeft",
      "JawRight",
      "JawOpen",
      "MouthClose",
      "MouthFunnel",
      "MouthPucker",
      "MouthLeft",
      "MouthRight",
      "MouthSmileLeft",
      "MouthSmileRight",
      "MouthFrownLeft",
      "MouthFrownRight",
      "MouthDimpleLeft",
      "MouthDimpleRight",
      "MouthStretchLeft",
      "MouthStretchRight",
      "MouthRollLower",
      "MouthRollUpper",
      "MouthShrugLower",
      "MouthShrugUpper",
      "MouthPressLeft",
      "MouthPressRight",
      "MouthLowerDownLeft",
      "MouthLowerDownRight",
      "MouthUpperUpLeft",
      "MouthUpperUpRight",
      "BrowDownLeft",
      "BrowDownRight",
      "BrowInnerUp",
      "BrowOuterUpLeft",
      "BrowOuterUpRight",
      "CheekPuff",
      "CheekSquintLeft",
      "CheekSquintRight",
      "NoseSneerLeft",
      "NoseSneerRight",
      "TongueOut",
      "HeadYaw",
      "HeadPitch",
      "HeadRoll",
      "LeftEyeYaw",
      "LeftEyePitch",
      "LeftEyeRoll",
      "RightEyeYaw",
      "RightEyePitch",
      "RightEyeRoll",
  };
  return names;
}

std::string_view live_link_face_status_name(LiveLinkFaceStatus status) {
  switch (status) {
    case LiveLinkFaceStatus::kOk:
      return "ok";
    case LiveLinkFaceStatus::kShort:
      return "short";
    case LiveLinkFaceStatus::kWrongVersion:
      return "wrong_version";
    case LiveLinkFaceStatus::kTruncated:
      return "truncated";
    case LiveLinkFaceStatus::kWrongCount:
      return "wrong_count";
    case LiveLinkFaceStatus::kNonFinite:
      return "non_finite";
  }
  return "unknown";
}

LiveLinkFaceStatus decode_live_link_face(std::span<const std::uint8_t> bytes,
                                         LiveLinkFacePacket& packet) {
  if (bytes.size() < kLiveLinkFaceMinBytes) return LiveLinkFaceStatus::kShort;
  BigEndianReader in(bytes);
  packet.version = in.u8();
  if (packet.version != kLiveLinkFaceVersion) return LiveLinkFaceStatus::kWrongVersion;
  if (!in.string(kLiveLinkFaceMaxStringBytes, packet.device_id) ||
      !in.string(kLiveLinkFaceMaxStringBytes, packet.subject_name)) {
    return LiveLinkFaceStatus::kTruncated;
  }
  packet.frame_number = in.i32();
  packet.subframe = in.f32();
  packet.rate_numerator = in.i32();
  packet.rate_denominator = in.i32();
  if (in.is_overflow()) return LiveLinkFaceStatus::kTruncated;
  packet.has_curves = in.remaining() > 0;
  if (packet.has_curves) {
    if (in.u8() != kLiveLinkFaceCurveCount) return LiveLinkFaceStatus::kWrongCount;
    if (in.remaining() != 4 * kLiveLinkFaceCurveCount) return LiveLinkFaceStatus::kTruncated;
    for (float& curve : packet.curves) curve = in.f32();
  }
  if (!std::isfinite(packet.subframe) || packet.rate_numerator <= 0 ||
      packet.rate_denominator <= 0) {
    return LiveLinkFaceStatus::kNonFinite;
  }
  if (packet.has_curves) {
    for (const float curve : packet.curves) {
      if (!std::isfinite(curve)) return LiveLinkFaceStatus::kNonFinite;
    }
  }
  return LiveLinkFaceStatus::kOk;
}

void encode_live_link_face(const LiveLinkFacePacket& packet, std::string& out) {
  // Checked first: a refused packet appends nothing.
  check_length(packet.device_id, "device id");
  check_length(packet.subject_name, "subject name");
  out.push_back(static_cast<char>(packet.version));
  put_string(packet.device_id, out);
  put_string(packet.subject_name, out);
  put_u32(static_cast<std::uint32_t>(packet.frame_number), out);
  put_u32(std::bit_cast<std::uint32_t>(packet.subframe), out);
  put_u32(static_cast<std::uint32_t>(packet.rate_numerator), out);
  put_u32(static_cast<std::uint32_t>(packet.rate_denominator), out);
  if (!packet.has_curves) return;
  out.push_back(static_cast<char>(kLiveLinkFaceCurveCount));
  for (const float curve : packet.curves) put_u32(std::bit_cast<std::uint32_t>(curve), out);
}

}  // namespace facerelay::wire
