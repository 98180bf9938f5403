// The playback options every facerelay-replay mode shares: pacing, loops, output and the
// source id, parsed and checked once.
#pragma once

#include <cstddef>
#include <cstdint>

#include "clients/common/command_line.h"

namespace facerelay::replay {

struct PlaybackChoices {
  double speed = 1.0;           ///< --speed X: the take's clock runs X times as fast
  bool is_paced = true;         ///< false with --as-fast-as-possible
  std::uint64_t loops = 1;      ///< --loops N; 0: --loop, until interrupted
  bool is_quiet = false;        ///< --quiet
  std::uint32_t source_id = 0;  ///< --source-id, or the mode's default
};

/// Reads --speed, --as-fast-as-possible, --loop, --loops, --quiet and --source-id (default
/// `default_source_id`); throws cli::UsageError for a contradiction or a value out of range.
PlaybackChoices playback_choices(const cli::Options& options, std::uint32_t default_source_id);

/// The frames played, [first, end): --first-frame (0) and --frame-count (to the end) of a
/// take of `frame_count` frames; throws cli::UsageError when they select none.
struct FrameRange {
  std::size_t first = 0;
  std::size_t end = 0;
};
FrameRange frame_range(const cli::Options& options, std::size_t frame_count);

}  // namespace facerelay::replay
