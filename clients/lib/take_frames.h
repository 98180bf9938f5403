#pragma once
// Marker frames from a recorded core `Take` (C3D, TRC, or a Live Link Face take made
// into markers by the face kit): the stream description of the take and each frame's
// positions, validity bits and timecode in the wire's form.

#include <cstddef>
#include <cstdint>
#include <string>

#include "core/take.h"
#include "proto/facerelay.pb.h"

namespace facerelay::client {

/// A take's timecode on the wire: hours to frames as they are, the fraction of a frame
/// as `subframe` of 1000 `subframes_per_frame` (rounded, at most 999), `frame_rate` the
/// timecode's base rate, not drop-frame.
v1::Timecode wire_timecode(const Timecode& timecode);

/// The description of a take's marker stream: `source_id`, `revision`, `source_name`,
/// the take's marker names in order, its unit and rate.
/// \throw InvalidInputError (core/errors.h) when the take has no markers.
v1::StreamDescription stream_description(const Take& take, std::uint32_t source_id,
                                         const std::string& source_name,
                                         std::uint32_t revision = 1);

/// Fills `frame` with frame `f` of `take` for the stream `description`: source id and
/// revision from the description, marker_count, positions (float32, the take's unit)
/// and validity (wire::pack_markers: a marker the take marks invalid, every marker of a
/// lost frame, and a non-finite position are invalid), the take's timecode when it has
/// one (cleared otherwise). Sequence and capture time are the caller's: they are set to
/// `sequence` and `capture_time_ns`.
/// \throw InvalidInputError when `f` is out of range or the take's marker count is not
///        the description's.
void marker_frame(const Take& take, std::size_t f, const v1::StreamDescription& description,
                  std::uint64_t sequence, std::uint64_t capture_time_ns, v1::MarkerFrame& frame);

}  // namespace facerelay::client
