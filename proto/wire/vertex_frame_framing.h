#pragma once
// The final bytes of a vertex frame on the TCP stream, laid out once: the daemon writes
// the frame's fields and then encodes the vertices straight into their place, so a frame
// is serialized once, without a copy of its payload, and every subscriber of that encoding
// is sent the same immutable buffer.
//
// The bytes are exactly what `append_delimited(Envelope{vertex_frame = F})` gives for a
// frame F whose `payload` holds the encoded vertices, with `payload` (field 10) written
// after the other fields:
//
//   varint(E) · 0x3A varint(L) · <F's fields but payload> · 0x52 varint(P) · <P bytes>
//   [· 0x4D <scale, float32 little-endian>]
//
// where 0x3A is Envelope field 7 (vertex_frame, length-delimited), 0x52 VertexFrame field
// 10 (payload), P the payload size, L the frame's size and E the envelope's. The optional
// last 5 bytes are field 9 (scale, fixed32), placed after the payload because a
// delta-int16 scale is known only once the payload is encoded. Protobuf parsers accept
// fields in any order, so any parser reads it as that Envelope.

#include <cstddef>
#include <span>
#include <string>

#include "proto/facerelay.pb.h"

namespace facerelay::wire {

/// Where the caller writes what is known only after the layout.
struct VertexEnvelopeSlots {
  std::span<std::byte> payload;  ///< payload_size bytes, unspecified until written
  std::span<std::byte> scale;    ///< 4 bytes for write_scale; empty without a trailing scale
};

/// Lays out the delimited Envelope of `header` plus a payload of `payload_size` bytes, and
/// with `has_trailing_scale` a scale field after it, in `out` (replacing what it held).
/// \pre header.payload() is empty; header.scale() == 0 when has_trailing_scale
/// 	hrow std::invalid_argument when a precondition is broken; std::length_error when the
///        envelope would be 4 GiB or larger.
VertexEnvelopeSlots frame_vertex_envelope(const v1::VertexFrame& header, std::size_t payload_size,
                                          bool has_trailing_scale, std::string& out);

/// Writes `scale` as little-endian float32 into the slot of frame_vertex_envelope.
/// \pre slot.size() == 4
void write_scale(std::span<std::byte> slot, float scale);

}  // namespace facerelay::wire
