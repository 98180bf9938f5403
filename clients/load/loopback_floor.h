#pragma once
// The floor of a daemon run, measured in the same process on the same machine: the
// same vertex frames (the daemon's own, payload bytes and all), the same number of
// subscriber connections, the same rate and the same receive code, with nothing between
// the capture stamp and the socket but serializing the Envelope. A sender thread plays
// the daemon's part of the protocol (Welcome, the subscribe reply with the rest poses),
// then at every tick stamps each rig's frame with CLOCK_REALTIME, serializes it once
// and writes it to every connection (non-blocking, poll(2), so one slow connection does
// not hold the others); receiver threads are client::Client subscribers running
// receive_frames, as in a daemon run.

#include <atomic>
#include <cstddef>
#include <optional>
#include <span>
#include <vector>

#include "clients/load/run_tally.h"
#include "proto/facerelay.pb.h"

namespace facerelay::load {

/// One rig's frame for the floor.
struct FloorFrame {
  /// A vertex frame as the daemon sent it: rig id, vertex count, encoding, scale,
  /// payload and head pose are sent as they are; sequence, source sequence, capture and
  /// publish times are set per tick.
  v1::VertexFrame frame;
  /// #V by 3: the rest pose of the rig's delta-int16 subscription; empty for float32.
  std::vector<float> rest;
};

/// How the floor runs.
struct FloorOptions {
  std::size_t connections = 1;  ///< receiver connections, each subscribed to every rig
  v1::VertexEncoding encoding = v1::VERTEX_ENCODING_FLOAT32;  ///< what the receivers ask
  double rate_hz = 120.0;               ///< ticks per second (every rig's frame at each tick)
  bool is_as_fast_as_possible = false;  ///< next tick once every connection took the last
  double warmup_s = 1.0;
  double duration_s = 10.0;
  std::optional<int> daemon_pid;  ///< its CPU over the run (it should idle)
  /// Set (a signal) to end the run early. \pre not null
  const std::atomic<bool>* interrupted = nullptr;
};

/// Runs the floor for `frames` (one per rig; their rig ids name the rigs).
/// \throw client::ClientError or std::system_error when a socket fails, or what a
///        receiver threw.
RunTally loopback_floor(std::span<const FloorFrame> frames, const FloorOptions& options);

}  // namespace facerelay::load
