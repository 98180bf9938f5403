#pragma once
// Ingest: bytes from the network to checked marker samples. One object for both
// transports: UDP datagrams (reassembled from fragments) and the descriptions and frames
// TCP sessions pass on. It keeps each source's description and sequence, checks every
// frame against them (revision, marker count, sizes, unit, finiteness) and hands each
// frame that passes, in arrival order, to its sink.
//
// Units: a frame keeps its source's unit; each rig converts into its own when it gathers
// its markers (rig_channel.h), so one source can drive rigs in centimetres and in metres.
// A description with LENGTH_UNIT_UNSPECIFIED is kept, but its frames are refused
// (BadInput::kUnspecifiedUnit): a stream of unknown scale would be remapped wrong.
//
// Plausibility: a valid marker with a non-finite coordinate, a coordinate beyond
// `max_marker_coordinate_m` metres, or (once the actor is calibrated) further than
// `marker_range_factor` times the neutral's radius from the frame's median marker (the
// per-axis median of the valid markers, which a few absurd markers cannot move) is used
// as invalid, and counted (nan_positions, implausible_markers). The neutral's radius is
// the largest distance of its valid markers from their centroid (at least 1 cm).
//
// Marker filter (IngestOptions::marker_filter, facerelayd --marker-filter): each
// source's frames that pass, in order, go through the source's own MarkerOneEuroFilter
// (core/one_euro_filter.h) before the rigs see them, so every rig of the source is
// remapped from the same filtered markers (and calibrate_actor's newest frame is a
// filtered one). Its time is the frame's source_time_s when the source has one (the
// capture system's clock), else capture_time_ns. The filter starts afresh when the
// source's description changes and when the actor recalibrates (reset_filter).
//
// Sequence: each source's SequenceTracker drops a frame whose sequence jumps further
// than `max_sequence_jump` without moving its highest (sequence_jump), so one spoofed
// frame cannot make the real ones stale.
//
// Thread-safe. One lock guards the sources and the reassembler; the sink is called under
// it, so every rig sees one source's frames in arrival order across the UDP socket and
// the TCP sessions. The sink must not block (the daemon's posts to the rigs' strands).

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "core/one_euro_filter.h"
#include "proto/facerelay.pb.h"
#include "proto/wire/fragmentation.h"
#include "proto/wire/sequence_tracker.h"
#include "server/actor_neutrals.h"
#include "server/bad_input.h"
#include "server/marker_sample.h"
#include "server/metrics.h"

namespace facerelay::server {

/// A frame checked against its source: the sample, or why it does not fit.
struct CheckedFrame {
  std::shared_ptr<MarkerSample> sample;  ///< null when refused; not yet shared
  BadInput reason = BadInput::kCount;    ///< with a null sample
  std::string error;                     ///< with a null sample: the cause, for a human
};

/// The limits of Ingest, from ServerOptions (options.h documents each).
struct IngestOptions {
  /// The actors' neutrals, for the plausible range; null: the absolute bound only.
  const ActorNeutrals* neutrals = nullptr;
  std::uint32_t marker_range_factor = 10;
  std::uint32_t max_marker_coordinate_m = 1000;
  std::uint64_t max_sequence_jump = 65536;
  /// The per-source marker filter; empty: none.
  std::optional<OneEuroOptions> marker_filter;
};

class Ingest {
 public:
  using FrameSink = std::function<void(const std::shared_ptr<const MarkerSample>&)>;

  Ingest(BadInputCounters& bad_input, FrameSink sink, IngestOptions options = {});

  /// One UDP datagram: a `Datagram` (a description, a frame or a fragment).
  void datagram(std::string_view bytes);
  /// A description (from UDP or a TCP session).
  void description(const v1::StreamDescription& description);
  /// A frame (from UDP or a TCP session): checked, sequenced, handed to the sink.
  /// \param curves the frame's blendshape curves (MarkerSample::curves): given by the Live
  ///        Link Face listener only, whose curves come from its own decoder
  /// \param is_remote a frame another node ingested, from NATS (remote_source.h): checked
  ///        like any, not filtered again (it was where it came in), marked so that it is
  ///        not published again (MarkerSample::is_remote)
  void frame(const v1::MarkerFrame& frame, std::span<const float> curves = {},
             bool is_remote = false);

  /// Checks a frame given by a client (a calibration neutral) against the description of
  /// `frame.source_id()`, without counting or sequencing it.
  CheckedFrame check(const v1::MarkerFrame& frame) const;

  /// Forgets the marker filter's state of `source_id` (its actor recalibrated): its next
  /// frame passes through unfiltered and starts the filter again. No-op without a filter.
  void reset_filter(std::uint32_t source_id);

  /// The newest frame received from `source_id`, or null with `why` set.
  std::shared_ptr<const MarkerSample> newest(std::uint32_t source_id, std::string& why) const;

  /// Appends the SourceStats of every source, and source 0 for what names no source.
  void add_stats(v1::GetStatsResult& result) const;
  /// Appends facerelay_marker_frames_received_total{source_id}.
  void add_metrics(MetricsText& metrics) const;

 private:
  struct Source {
    std::shared_ptr<const Description> description;
    wire::SequenceTracker tracker;
    std::shared_ptr<const MarkerSample> newest;
    std::uint64_t frames_received = 0;
    std::uint64_t markers_invalid = 0;
    std::optional<MarkerOneEuroFilter> filter;  // made on the first frame of a description
  };

  CheckedFrame checked(const v1::MarkerFrame& frame) const;  // under mutex_

  // Marks the implausible valid markers of `sample` invalid; returns how many.
  std::size_t drop_implausible(MarkerSample& sample) const;

  BadInputCounters& bad_input_;
  FrameSink sink_;
  IngestOptions options_;
  mutable std::mutex mutex_;
  std::map<std::uint32_t, Source> sources_;
  wire::Reassembler reassembler_;
  std::string reassembled_;
};

}  // namespace facerelay::server
