#pragma once
// The two encodings of a `VertexFrame.payload`: plain float32, and int16 deltas from the
// rig's rest positions with one scale per frame. Both encode into and decode from
// caller-provided buffers, so a publisher that reuses its buffers allocates nothing per
// frame.
//
// Error of the delta-int16 encoding. With d = p − r (position minus rest, per coordinate)
// and D = max |d| over the frame, the encoder picks scale s = D / 32767 and sends
// q = round(d / s); the decoder returns r + s q. So |p − (r + s q)| ≤ s / 2 = D / 65534,
// plus the rounding of the float32 sum (half an ulp of |p|, 1e-6 cm for an ICT head
// within 16 cm of the origin). The project's bound is 0.01 mm: for the ICT head, whose
// unit is cm, s / 2 ≤ 0.001 cm holds while D ≤ 65534 × 0.001 cm = 65.5 cm, far beyond any
// facial motion (expression deltas of the ICT model stay within a few cm, which gives
// about 0.0005 mm). A frame whose largest delta exceeds what the caller tolerates is
// still encoded; `DeltaInt16Encoding::error_bound` says what was achieved, and the
// caller may send VERTEX_ENCODING_FLOAT32 instead (`is_within`).

#include <cstddef>
#include <cstdint>
#include <span>

namespace facerelay::wire {

/// Payload size of V vertices in VERTEX_ENCODING_FLOAT32: 12 V bytes.
constexpr std::size_t float32_payload_size(std::size_t vertex_count) {
  return vertex_count * 3 * sizeof(float);
}

/// Payload size of V vertices in VERTEX_ENCODING_DELTA_INT16: 6 V bytes, half of float32.
constexpr std::size_t delta_int16_payload_size(std::size_t vertex_count) {
  return vertex_count * 3 * sizeof(std::int16_t);
}

/// Writes `positions` (#V by 3, row-major x y z) as little-endian float32 to `payload`,
/// bit for bit.
/// \pre positions.size() % 3 == 0, payload.size() == float32_payload_size(#V)
/// \throw std::invalid_argument when a size breaks the precondition.
void encode_float32(std::span<const float> positions, std::span<std::byte> payload);

/// Reads a little-endian float32 payload into `positions` (#V by 3), bit for bit.
/// \pre positions.size() % 3 == 0, payload.size() == float32_payload_size(#V)
/// \throw std::invalid_argument when a size breaks the precondition.
void decode_float32(std::span<const std::byte> payload, std::span<float> positions);

/// What `encode_delta_int16` achieved.
struct DeltaInt16Encoding {
  /// The quantization step s (position = rest + s q), in the positions' unit; 0 when the
  /// frame equals the rest pose. Goes to `VertexFrame.scale`.
  float scale = 0.0f;
  /// s / 2: the largest quantization error of a coordinate, in the positions' unit
  /// (float32 rounding of the decoded sum comes on top, see the file comment).
  float error_bound = 0.0f;
  /// max |p − r| over all coordinates.
  float max_delta = 0.0f;
  /// False when a position or rest coordinate was NaN or infinite: the payload is then
  /// meaningless and the frame must be sent as float32.
  bool is_finite = true;

  /// True when the payload is usable and its error is at most `max_error`.
  bool is_within(float max_error) const { return is_finite && error_bound <= max_error; }
};

/// The project's bound on the delta-int16 error for the ICT head (unit cm): 0.01 mm.
inline constexpr float kIctMaxDeltaInt16Error = 0.001f;

/// Encodes `positions` as int16 deltas from `rest` (both #V by 3, row-major) with the
/// per-frame scale s = max |p − r| / 32767, writing 3 V little-endian int16 to `payload`.
/// \pre positions.size() == rest.size(), positions.size() % 3 == 0,
///      payload.size() == delta_int16_payload_size(#V)
/// \throw std::invalid_argument when a size breaks the precondition.
DeltaInt16Encoding encode_delta_int16(std::span<const float> positions, std::span<const float> rest,
                                      std::span<std::byte> payload);

/// Decodes a delta-int16 payload: positions = rest + scale q (#V by 3).
/// \pre positions.size() == rest.size(), positions.size() % 3 == 0,
///      payload.size() == delta_int16_payload_size(#V)
/// \throw std::invalid_argument when a size breaks the precondition.
void decode_delta_int16(std::span<const std::byte> payload, float scale,
                        std::span<const float> rest, std::span<float> positions);

}  // namespace facerelay::wire
