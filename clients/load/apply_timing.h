#pragma once
// The Remapper's own time per frame for a rig file, measured in-process: the part of a
// daemon run's latency that is the remap itself, beside the floor's transport.

#include <cstddef>
#include <filesystem>

#include "core/take.h"

namespace facerelay::load {

/// Apply time of one rig over a take.
struct ApplyTiming {
  std::size_t frames = 0;
  double median_us = 0.0;
  double p99_us = 0.0;
  std::size_t vertex_count = 0;
};

/// Reads `rig_file` (core's read_rig), makes a Remapper with the default options (as the
/// daemon does), calibrates it on frame 0 of `take` and times apply() on every frame of
/// the take, each call on the monotonic clock. The take's markers are matched to the
/// rig's by name (one the take lacks is invalid in every frame) and must be in the rig's
/// unit (the face kit's takes and the ICT rigs are in cm).
/// \throw what read_rig, the Remapper and calibrate throw (IoError, InvalidInputError).
ApplyTiming apply_timing(const std::filesystem::path& rig_file, const Take& take);

}  // namespace facerelay::load
