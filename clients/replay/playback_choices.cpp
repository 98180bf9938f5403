#include "clients/replay/playback_choices.h"

#include <algorithm>
#include <string>

namespace facerelay::replay {

using cli::parse_count;
using cli::parse_number;
using cli::UsageError;

PlaybackChoices playback_choices(const cli::Options& options, std::uint32_t default_source_id) {
  if (options.has("--speed") && options.has("--as-fast-as-possible"))
    throw UsageError("--speed and --as-fast-as-possible exclude each other");
  if (options.has("--loop") && options.has("--loops"))
    throw UsageError("--loop and --loops exclude each other");
  PlaybackChoices c;
  c.is_quiet = options.has("--quiet");
  if (options.has("--speed")) c.speed = parse_number("--speed", options.value("--speed"));
  if (!(c.speed > 0.0)) throw UsageError("option --speed needs a positive factor");
  c.is_paced = !options.has("--as-fast-as-possible");
  if (options.has("--loop")) {
    c.loops = 0;
  } else if (options.has("--loops")) {
    c.loops = parse_count("--loops", options.value("--loops"));
    if (c.loops == 0) throw UsageError("option --loops needs at least 1");
  }
  const std::uint64_t source_id = options.has("--source-id")
                                      ? parse_count("--source-id", options.value("--source-id"))
                                      : default_source_id;
  if (source_id == 0 || source_id > 0xffffffffu)
    throw UsageError("option --source-id needs a number in 1..4294967295 (0 names no source)");
  c.source_id = static_cast<std::uint32_t>(source_id);
  return c;
}

FrameRange frame_range(const cli::Options& options, std::size_t frame_count) {
  const std::size_t first = options.has("--first-frame")
                                ? parse_count("--first-frame", options.value("--first-frame"))
                                : 0;
  if (first >= frame_count) {
    throw UsageError("--first-frame " + std::to_string(first) + " of a take of " +
                     std::to_string(frame_count) + " frames");
  }
  std::size_t count = frame_count - first;
  if (options.has("--frame-count")) {
    count =
        std::min<std::size_t>(count, parse_count("--frame-count", options.value("--frame-count")));
    if (count == 0) throw UsageError("option --frame-count needs at least 1");
  }
  return {first, first + count};
}

}  // namespace facerelay::replay
