#include "clients/lib/take_frames.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/errors.h"
#include "proto/wire/length_unit.h"
#include "proto/wire/marker_packing.h"

namespace facerelay::client {

v1::Timecode wire_timecode(const Timecode& timecode) {
  constexpr std::uint32_t kSubframes = 1000;
  v1::Timecode out;
  out.set_hours(static_cast<std::uint32_t>(std::max(timecode.hours, 0)));
  out.set_minutes(static_cast<std::uint32_t>(std::max(timecode.minutes, 0)));
  out.set_seconds(static_cast<std::uint32_t>(std::max(timecode.seconds, 0)));
  out.set_frames(static_cast<std::uint32_t>(std::max(timecode.frames, 0)));
  const double sub = std::clamp(std::round(timecode.subframe * kSubframes), 0.0,
                                static_cast<double>(kSubframes - 1));
  out.set_subframe(static_cast<std::uint32_t>(sub));
  out.set_subframes_per_frame(kSubframes);
  out.set_frame_rate(static_cast<std::uint32_t>(std::max(timecode.base_rate, 0)));
  out.set_is_drop_frame(false);
  return out;
}

v1::StreamDescription stream_description(const Take& take, std::uint32_t source_id,
                                         const std::string& source_name, std::uint32_t revision) {
  if (take.marker_count() == 0) {
    throw InvalidInputError(
        "stream_description: the take has no markers (a Live Link Face take "
        "needs the face kit to become markers)");
  }
  v1::StreamDescription d;
  d.set_source_id(source_id);
  d.set_revision(revision);
  d.set_source_name(source_name);
  for (const std::string& name : take.marker_names) d.add_marker_names(name);
  d.set_unit(wire::length_unit(take.units));
  d.set_frame_rate_hz(take.rate_hz);
  return d;
}

void marker_frame(const Take& take, std::size_t f, const v1::StreamDescription& description,
                  std::uint64_t sequence, std::uint64_t capture_time_ns, v1::MarkerFrame& frame) {
  if (f >= take.frame_count()) {
    throw InvalidInputError("marker_frame: frame " + std::to_string(f) + " of a take of " +
                            std::to_string(take.frame_count()) + " frames");
  }
  const std::size_t M = take.marker_count();
  if (static_cast<std::size_t>(description.marker_names_size()) != M) {
    throw InvalidInputError("marker_frame: the take has " + std::to_string(M) +
                            " markers, the description " +
                            std::to_string(description.marker_names_size()));
  }
  // Small (tens of markers): the scratch is thread-local rather than the caller's.
  thread_local std::vector<float> positions;
  thread_local std::vector<std::uint8_t> valid;
  positions.resize(3 * M);
  valid.resize(M);
  for (std::size_t m = 0; m < M; ++m) {
    const Eigen::Vector3d& p = take.position(f, m);
    for (int a = 0; a < 3; ++a)
      positions[3 * m + static_cast<std::size_t>(a)] = static_cast<float>(p[a]);
    valid[m] = take.is_valid(f, m) ? 1 : 0;
  }
  frame.set_source_id(description.source_id());
  frame.set_description_revision(description.revision());
  frame.set_sequence(sequence);
  frame.set_capture_time_ns(capture_time_ns);
  if (f < take.timecodes.size() && take.timecodes[f]) {
    *frame.mutable_timecode() = wire_timecode(*take.timecodes[f]);
  } else {
    frame.clear_timecode();
  }
  wire::pack_markers(positions, valid, frame);
}

}  // namespace facerelay::client
