#pragma once
// What ingest hands to the rigs: a source's description and its checked frames, both
// immutable once published, shared by every rig bound to the source.

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/units.h"
#include "proto/facerelay.pb.h"

namespace facerelay::server {

/// A source's `StreamDescription` as the rigs need it.
struct Description {
  std::uint32_t source_id = 0;
  std::uint32_t revision = 0;
  std::string source_name;
  std::vector<std::string> marker_names;  ///< #M, the order of every frame's markers
  /// The unit of the frames' positions; empty for LENGTH_UNIT_UNSPECIFIED (or an unknown
  /// value), whose frames are refused (BadInput::kUnspecifiedUnit).
  std::optional<Units> units;
  double frame_rate_hz = 0.0;  ///< nominal, as the source stated it (0: not stated)
};

/// One checked frame of a source, in the source's marker order and unit.
struct MarkerSample {
  /// Never null; its `units` is set (ingest refuses frames of a description without one).
  std::shared_ptr<const Description> description;
  std::uint64_t sequence = 0;
  std::uint64_t capture_time_ns = 0;
  v1::Timecode timecode;
  double source_time_s = 0.0;          ///< MarkerFrame.source_time_s: the capture system's clock
  std::vector<float> positions;        ///< #M by 3, the description's unit
  std::vector<std::uint8_t> validity;  ///< #M, 1 for a valid marker (finite coordinates)
  /// The frame's blendshape curves, in wire::live_link_face_curve_names() order (61), for
  /// the rigs driven by curves (RIG_DRIVE_CURVES); filled by the Live Link Face listener
  /// only, and only for a frame with a face: empty for every other frame.
  std::vector<float> curves;
  std::chrono::steady_clock::time_point ingest_time;
  /// Ingested by another node of the cluster and received over NATS (remote_source.h):
  /// not published on NATS again.
  bool is_remote = false;

  /// Valid markers.
  std::uint32_t valid_count() const {
    std::uint32_t valid = 0;
    for (const std::uint8_t v : validity) valid += v != 0;
    return valid;
  }
};

}  // namespace facerelay::server
