#include "proto/wire/vertex_frame_framing.h"

#include <cstdint>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "proto/wire/framing.h"

namespace facerelay::wire {

namespace {

// Tags: field number << 3 | wire type 2 (length-delimited); both fit one byte.
constexpr std::byte kEnvelopeVertexFrameTag{(7 << 3) | 2};
constexpr std::byte kVertexFramePayloadTag{(10 << 3) | 2};
// Field 9, wire type 5 (32-bit fixed).
constexpr std::byte kVertexFrameScaleTag{(9 << 3) | 5};

std::uint32_t checked_length(std::size_t size) {
  if (size > std::numeric_limits<std::uint32_t>::max() - 16) {
    throw std::length_error("frame_vertex_envelope: a " + std::to_string(size) +
                            "-byte frame does not fit a 32-bit length");
  }
  return static_cast<std::uint32_t>(size);
}

}  // namespace

VertexEnvelopeSlots frame_vertex_envelope(const v1::VertexFrame& header, std::size_t payload_size,
                                          bool has_trailing_scale, std::string& out) {
  if (!header.payload().empty()) {
    throw std::invalid_argument(
        "frame_vertex_envelope: the header's payload must be empty, it has " +
        std::to_string(header.payload().size()) + " bytes");
  }
  if (has_trailing_scale && header.scale() != 0.0f) {
    throw std::invalid_argument(
        "frame_vertex_envelope: the header's scale must be 0 with a trailing scale");
  }
  const std::size_t fields = header.ByteSizeLong();
  const std::uint32_t payload = checked_length(payload_size);
  const std::size_t trailer = has_trailing_scale ? 1 + sizeof(float) : 0;
  const std::uint32_t frame =
      checked_length(fields + 1 + varint32_size(payload) + payload_size + trailer);
  const std::uint32_t envelope = checked_length(1 + varint32_size(frame) + std::size_t{frame});
  out.resize(varint32_size(envelope) + std::size_t{envelope});

  std::span<std::byte> rest(reinterpret_cast<std::byte*>(out.data()), out.size());
  rest = rest.subspan(write_varint32(envelope, rest));
  rest[0] = kEnvelopeVertexFrameTag;
  rest = rest.subspan(1);
  rest = rest.subspan(write_varint32(frame, rest));
  // SerializeWithCachedSizesToArray reuses the size ByteSizeLong just cached.
  header.SerializeWithCachedSizesToArray(reinterpret_cast<std::uint8_t*>(rest.data()));
  rest = rest.subspan(fields);
  rest[0] = kVertexFramePayloadTag;
  rest = rest.subspan(1);
  rest = rest.subspan(write_varint32(payload, rest));
  VertexEnvelopeSlots slots;
  slots.payload = rest.first(payload_size);
  if (has_trailing_scale) {
    rest = rest.subspan(payload_size);
    rest[0] = kVertexFrameScaleTag;
    slots.scale = rest.subspan(1, sizeof(float));
    write_scale(slots.scale, 0.0f);
  }
  return slots;
}

void write_scale(std::span<std::byte> slot, float scale) {
  if (slot.size() != sizeof(float)) {
    throw std::invalid_argument("write_scale: the slot has " + std::to_string(slot.size()) +
                                " bytes, not 4");
  }
  std::uint32_t bits;
  std::memcpy(&bits, &scale, sizeof bits);
  for (std::size_t i = 0; i < sizeof bits; ++i) slot[i] = std::byte((bits >> (8 * i)) & 0xFF);
}

}  // namespace facerelay::wire
