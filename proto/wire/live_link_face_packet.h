#pragma once
// The UDP datagram of Epic's Live Link Face app (iPhone, "Live Link (ARKit)" mode): one
// datagram per captured frame, default port 11111. Pure bytes <-> struct, no sockets.
//
// Written from the public descriptions of the format, which agree on every field:
// - Unreal Engine's AppleARKitFaceSupport plugin, AppleARKitLiveLinkSource.cpp:
//   FAppleARKitLiveLinkRemotePublisher::PublishBlendShapes writes, with the network-byte-
//   order serialiser (FNboSerializeToBuffer), BLEND_SHAPE_PACKET_VER (uint8, 6), the
//   device id, the subject name, the FQualifiedFrameTime, the blendshape count (uint8,
//   EARFaceBlendShape::MAX = 61) and the 61 floats; FAppleARKitLiveLinkRemoteListener
//   checks the version and the count and drops a packet that overflows.
// - aelzeiny/Animoji livelink.py: '>B' version (== 6), '>i' length then UTF-8 bytes for
//   each string, '>ifii' frame time, '>B' count (== 61), 61 big-endian float32.
// - JimWest/PyLiveLinkFace pylivelinkface.py: the same offsets ('!i' name length,
//   '!if2i' frame time, 'B' count, '!61f'); its encoder writes the version as '<I' and
//   a "$"-prefixed 36-character UUID, which is byte for byte uint8 6, int32 BE 36 ('$' is
//   0x24) and the UUID.
// - Animoji's notebook "Livelink UDP Structure Unpackin'.ipynb" decodes a capture of the
//   app's stream (frame time 1096414 + 0.255 at 60/1, 61 curves) and meets datagrams that
//   end after the frame time, without count and curves; Unreal's listener drops any
//   datagram not longer than a full one's minimum. Here such a header-only datagram is
//   read as a frame without a face (has_curves = false); that the app sends them while it
//   tracks no face is this project's reading, not a documented fact.
//
// Layout (every integer and float big-endian):
//
//   uint8   version                = 6
//   int32   device id length L1    bytes, then L1 bytes of UTF-8 (the app: a UUID)
//   int32   subject name length L2 bytes, then L2 bytes of UTF-8 (the app's subject name)
//   int32   frame number           } FQualifiedFrameTime: FFrameTime (frame, subframe
//   float32 subframe               }   in [0, 1)) at FFrameRate numerator / denominator
//   int32   rate numerator         }   frames per second (timecode frames: the app
//   int32   rate denominator       }   counts 60 per second)
//   uint8   curve count            = 61       } absent in a header-only datagram
//   float32 curves[61]                        }   (no face tracked)
//
// Curves in order: ARKit's 52 blendshapes (EyeBlinkLeft ... TongueOut, weights in
// [0, 1]), then HeadYaw, HeadPitch, HeadRoll, LeftEyeYaw, LeftEyePitch, LeftEyeRoll,
// RightEyeYaw, RightEyePitch, RightEyeRoll (radians): Unreal's EARFaceBlendShape order,
// which all three sources give (live_link_face_curve_names()). The names are the app's
// CSV header's; the CSV orders two pairs differently (JawRight before JawLeft,
// MouthRight before MouthLeft), so curves are matched by name, never by column.

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

namespace facerelay::wire {

/// The packet version the decoder reads (BLEND_SHAPE_PACKET_VER).
inline constexpr std::uint8_t kLiveLinkFaceVersion = 6;
/// Curves of a full datagram: 52 blendshapes, 3 head and 6 eye angles.
inline constexpr std::size_t kLiveLinkFaceCurveCount = 61;
/// Longest device id or subject name accepted, bytes (Unreal's receive buffer holds 256
/// characters of each).
inline constexpr std::size_t kLiveLinkFaceMaxStringBytes = 256;
/// Bytes of a datagram with empty strings and no curves: 1 + 4 + 4 + 16.
inline constexpr std::size_t kLiveLinkFaceMinBytes = 25;
/// Bytes of the largest datagram accepted: both strings of the longest and 61 curves.
inline constexpr std::size_t kLiveLinkFaceMaxBytes =
    kLiveLinkFaceMinBytes + 2 * kLiveLinkFaceMaxStringBytes + 1 + 4 * kLiveLinkFaceCurveCount;

/// The 61 curve names in datagram order, as the app's CSV header spells them.
const std::array<std::string_view, kLiveLinkFaceCurveCount>& live_link_face_curve_names();

/// One datagram.
struct LiveLinkFacePacket {
  std::uint8_t version = kLiveLinkFaceVersion;
  std::string device_id;     ///< at most kLiveLinkFaceMaxStringBytes
  std::string subject_name;  ///< at most kLiveLinkFaceMaxStringBytes
  std::int32_t frame_number = 0;
  float subframe = 0.0f;  ///< fraction of frame_number's frame, in [0, 1)
  std::int32_t rate_numerator = 60;
  std::int32_t rate_denominator = 1;
  /// False for a header-only datagram (no face tracked): no count, no curves.
  bool has_curves = true;
  std::array<float, kLiveLinkFaceCurveCount> curves{};  ///< meaningful with has_curves
};

/// What decode_live_link_face() found; everything but kOk drops the datagram.
enum class LiveLinkFaceStatus {
  kOk,
  kShort,         ///< fewer than kLiveLinkFaceMinBytes bytes
  kWrongVersion,  ///< the first byte is not kLiveLinkFaceVersion
  kTruncated,     ///< a field runs past the end, a string length is negative or over
                  ///< kLiveLinkFaceMaxStringBytes, or bytes follow the curves
  kWrongCount,    ///< the curve count is not kLiveLinkFaceCurveCount
  kNonFinite,     ///< a curve, the subframe, or the rate is NaN or infinite / not positive
};

/// A short name of `status` for logs ("wrong_version").
std::string_view live_link_face_status_name(LiveLinkFaceStatus status);

/// Decodes one datagram into `packet` (reusing its strings' capacity). A datagram that
/// ends right after the frame time is header-only (has_curves = false). Checks, in this
/// order: the length (kShort), the version, the strings and the frame time
/// (kTruncated), the count, the curves' bytes and nothing after them (kTruncated), and
/// that the subframe and every curve are finite and the rate's numerator and
/// denominator positive (kNonFinite). `packet` is unspecified unless kOk.
/// A bad datagram is expected input on a UDP port, hence a status, not an exception.
LiveLinkFaceStatus decode_live_link_face(std::span<const std::uint8_t> bytes,
                                         LiveLinkFacePacket& packet);

/// Appends the datagram of `packet` to `out` (header-only when !has_curves): what the
/// app sends, so decode_live_link_face(encode) gives `packet` back.
/// \throw std::invalid_argument when a string is longer than kLiveLinkFaceMaxStringBytes
///        (and `out` is left as it was).
void encode_live_link_face(const LiveLinkFacePacket& packet, std::string& out);

}  // namespace facerelay::wire
