#pragma once
// Packing of a `MarkerFrame`'s markers: positions as M × 3 little-endian float32 in
// `positions`, validity as ceil(M / 8) bytes of bits (LSB first) in `validity`.

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

#include "proto/facerelay.pb.h"

namespace facerelay::wire {

/// Bytes of a validity bit set for `marker_count` markers: ceil(M / 8).
constexpr std::size_t validity_size(std::size_t marker_count) { return (marker_count + 7) / 8; }

/// Whether marker `index` is set in a validity bit set; false past its end.
bool is_marker_valid(const std::string& validity, std::size_t index);

/// Sets `frame`'s marker_count, positions and validity from `positions` (#M by 3,
/// row-major x y z) and `is_valid` (#M, nonzero = valid). A marker marked valid with a
/// NaN or infinite coordinate is sent as invalid. Reuses the frame's string capacity.
/// \pre positions.size() == 3 × is_valid.size()
/// \throw std::invalid_argument when the sizes disagree.
void pack_markers(std::span<const float> positions, std::span<const std::uint8_t> is_valid,
                  v1::MarkerFrame& frame);

/// As above, a marker being valid when its three coordinates are finite.
/// \pre positions.size() % 3 == 0
/// \throw std::invalid_argument otherwise.
void pack_markers(std::span<const float> positions, v1::MarkerFrame& frame);

/// What `unpack_markers` found.
enum class UnpackStatus {
  kOk,
  kWrongMarkerCount,    ///< frame.marker_count() differs from the output's #M
  kMalformedPositions,  ///< positions is not 12 M bytes
  kMalformedValidity,   ///< validity is not ceil(M / 8) bytes
};

/// Reads `frame`'s markers into `positions` (#M by 3) and `is_valid` (#M, 1 or 0); an
/// invalid marker's coordinates are set to NaN. Nothing is written unless kOk.
/// A bad frame is expected input on a UDP port, hence a status, not an exception.
/// \pre positions.size() == 3 × is_valid.size()
/// \throw std::invalid_argument when the output sizes disagree.
UnpackStatus unpack_markers(const v1::MarkerFrame& frame, std::span<float> positions,
                            std::span<std::uint8_t> is_valid);

}  // namespace facerelay::wire
