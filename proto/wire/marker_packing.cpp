#include "proto/wire/marker_packing.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "proto/wire/vertex_encoding.h"

namespace facerelay::wire {

namespace {

bool is_finite_marker(std::span<const float> positions, std::size_t i) {
  return std::isfinite(positions[3 * i]) && std::isfinite(positions[3 * i + 1]) &&
         std::isfinite(positions[3 * i + 2]);
}

// Fills the frame from #M by 3 positions, marker i being sent as valid when
// `is_flagged(i)` and its coordinates are finite.
template <class IsFlagged>
void pack(std::span<const float> positions, IsFlagged is_flagged, v1::MarkerFrame& frame) {
  const std::size_t count = positions.size() / 3;
  frame.set_marker_count(static_cast<std::uint32_t>(count));
  std::string& bytes = *frame.mutable_positions();
  bytes.resize(float32_payload_size(count));
  encode_float32(positions,
                 std::span<std::byte>(reinterpret_cast<std::byte*>(bytes.data()), bytes.size()));
  std::string& bits = *frame.mutable_validity();
  bits.assign(validity_size(count), '\0');
  for (std::size_t i = 0; i < count; ++i) {
    if (is_flagged(i) && is_finite_marker(positions, i)) {
      bits[i / 8] = static_cast<char>(static_cast<unsigned char>(bits[i / 8]) | (1u << (i % 8)));
    }
  }
}

}  // namespace

bool is_marker_valid(const std::string& validity, std::size_t index) {
  if (index / 8 >= validity.size()) return false;
  return (static_cast<unsigned char>(validity[index / 8]) >> (index % 8)) & 1u;
}

void pack_markers(std::span<const float> positions, std::span<const std::uint8_t> is_valid,
                  v1::MarkerFrame& frame) {
  if (positions.size() != 3 * is_valid.size()) {
    throw std::invalid_argument("pack_markers: " + std::to_string(positions.size()) +
                                " coordinates for " + std::to_string(is_valid.size()) +
                                " validity flags");
  }
  pack(
      positions, [&](std::size_t i) { return is_valid[i] != 0; }, frame);
}

void pack_markers(std::span<const float> positions, v1::MarkerFrame& frame) {
  if (positions.size() % 3 != 0) {
    throw std::invalid_argument("pack_markers: " + std::to_string(positions.size()) +
                                " coordinates is not a multiple of 3");
  }
  pack(
      positions, [](std::size_t) { return true; }, frame);
}

UnpackStatus unpack_markers(const v1::MarkerFrame& frame, std::span<float> positions,
                            std::span<std::uint8_t> is_valid) {
  if (positions.size() != 3 * is_valid.size()) {
    throw std::invalid_argument("unpack_markers: " + std::to_string(positions.size()) +
                                " coordinates for " + std::to_string(is_valid.size()) +
                                " validity flags");
  }
  const std::size_t count = is_valid.size();
  if (frame.marker_count() != count) return UnpackStatus::kWrongMarkerCount;
  if (frame.positions().size() != float32_payload_size(count)) {
    return UnpackStatus::kMalformedPositions;
  }
  if (frame.validity().size() != validity_size(count)) return UnpackStatus::kMalformedValidity;

  decode_float32(
      std::span<const std::byte>(reinterpret_cast<const std::byte*>(frame.positions().data()),
                                 frame.positions().size()),
      positions);
  constexpr float kNan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < count; ++i) {
    is_valid[i] = is_marker_valid(frame.validity(), i) ? 1 : 0;
    if (is_valid[i] == 0) {
      positions[3 * i] = positions[3 * i + 1] = positions[3 * i + 2] = kNan;
    }
  }
  return UnpackStatus::kOk;
}

}  // namespace facerelay::wire
