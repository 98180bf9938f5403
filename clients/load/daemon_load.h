#pragma once
// The daemon side of facerelay-load: the rigs it drives (registered by the tool or
// already there), capture sources replaying the take over UDP (client::UdpSource, frames
// from client::marker_frame stamped with CLOCK_REALTIME as they are sent), and runs of
// S subscriber connections (client::Client, each subscribed to every rig) measured by
// receive_frames, with the daemon's own counters (GetStats, optionally /metrics) read
// around each run.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "clients/lib/client.h"
#include "clients/lib/marker_source.h"
#include "clients/load/load_options.h"
#include "clients/load/loopback_floor.h"
#include "clients/load/run_tally.h"
#include "core/take.h"

namespace facerelay::load {

/// A rig the runs drive.
struct LoadRig {
  std::uint32_t id = 0;
  std::string name;
  std::uint32_t vertex_count = 0;
  std::uint32_t source_id = 0;  ///< the source it is bound to
  std::string file;             ///< the rig file, when the tool registered it
};

/// A daemon under load. Not for concurrent use; each run starts and joins its threads.
class DaemonLoad {
 public:
  /// Connects to `options.control`; registers the `--register` rigs (a name already
  /// registered is reused), finds the `--rig` ones or the first `--rigs` R; opens the
  /// sources on `options.udp`, binds rig i to source i mod N and calibrates every source
  /// on frame 0 of `take`.
  /// \throw client::ClientError (the daemon refuses, times out, a rig is unknown),
  ///        InvalidInputError when the take has no frames.
  /// `options` and `take` must outlive the DaemonLoad.
  DaemonLoad(const LoadOptions& options, const Take& take);

  const std::vector<LoadRig>& rigs() const { return rigs_; }

  /// Streams at the options' rate (120 Hz as fast as possible) and subscribes to one
  /// rig after the other until it sends a frame (after half a second of streaming),
  /// returning those frames with their subscription's rest poses: what the floor sends.
  /// \throw client::TimeoutError when a rig sends nothing within 5 s;
  ///        client::ClientError when `interrupted` is set meanwhile.
  std::vector<FloorFrame> probe(const std::atomic<bool>& interrupted);

  /// One measured run (`index` names its subscribers: "facerelay-load run INDEX sub J").
  RunTally run(std::size_t index, const std::atomic<bool>& interrupted);

 private:
  /// One capture source.
  struct Source {
    std::uint32_t id = 0;
    v1::StreamDescription description;
    std::unique_ptr<client::UdpSource> udp;
    std::uint64_t sequence = 0;     ///< of the last frame sent
    std::vector<std::size_t> rigs;  ///< indices into rigs_
  };
  /// How stream() paces and when it stops.
  struct StreamPlan {
    bool is_paced = true;
    double rate_hz = 120.0;
    RunWindow window;  ///< paced from `start`, stops at `count_until`
    const std::atomic<bool>* stop = nullptr;
    /// As fast as possible: #connections × #rigs newest source sequences received.
    const std::atomic<std::uint64_t>* newest = nullptr;
    std::size_t connections = 0;
  };

  /// The sources' loop (its own thread): marker frames of the take, in turn, looped.
  void stream(const StreamPlan& plan, RunTally& tally);
  void send_tick();
  void send(Source& source);

  const LoadOptions& options_;
  const Take& take_;
  std::vector<LoadRig> rigs_;
  std::vector<Source> sources_;
  std::size_t next_frame_ = 0;  ///< the take's frame the next tick sends
  v1::MarkerFrame frame_;       // reused
};

}  // namespace facerelay::load
