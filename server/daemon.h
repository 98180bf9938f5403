#pragma once
// facerelayd's server object, after Asio's http/server and Beast's chat-multi examples:
// it owns the io_context, the signal set, the UDP ingest socket, the TCP acceptor, the
// sessions and the rig registry.
//
// Data path. A `MarkerFrame` arrives over UDP (a `Datagram`, possibly in fragments) or
// over TCP (an `Envelope`); it is checked against its source's `StreamDescription`
// under the ingest lock and posted, in arrival order, to the strand of every rig bound
// to its source: one rig's frames are applied in order, different rigs concurrently on
// the worker threads. After `RemapStage::apply` the rig serializes the frame once per
// encoding its subscribers asked for into an immutable shared buffer, snapshots its
// subscriber list under a lock and, after releasing it, posts the buffer to each
// subscriber's strand. Each subscriber keeps a bounded queue that drops its oldest frame
// when full, so a stalled subscriber never holds up the others.
//
// Persistence. With a state directory (`ServerOptions::state_directory`) the registry is
// kept on disk by a `RegistryStore` (layout in registry_store.h): every registered rig's
// file is copied there, and its id, name, binding and calibration are saved on every
// change; construction reloads them, so ids stay the same and calibrations are
// re-applied. A file that does not load is logged and skipped. Without a state
// directory nothing is persisted.
//
// Errors. Construction (binding the sockets, reading the state directory) throws; afterwards
// nothing a peer sends throws: bad input is counted per `BadInput` reason and logged at a rate
// limit, and a request that cannot be served is answered with a status and a message.

#include <array>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/strand.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/fragmentation.h"
#include "proto/wire/sequence_tracker.h"
#include "server/metrics.h"
#include "server/metrics_endpoint.h"
#include "server/options.h"
#include "server/rate_limiter.h"
#include "server/registry_store.h"
#include "server/remap_stage.h"

namespace facerelay::server {

/// Why a piece of input was dropped (or, for kNanPositions, partly ignored).
enum class BadInput : std::size_t {
  kMalformedDatagram,  ///< a UDP datagram that is not a `Datagram` (or a bad fragment)
  kMalformedEnvelope,  ///< a TCP message that is not an `Envelope`, or a broken stream
  kUndescribedSource,  ///< a frame from a source whose description was never received
  kUnknownRevision,    ///< a frame naming a description revision not (yet) received
  kWrongMarkerCount,   ///< marker_count differs from the description's marker names
  kMalformedMarkers,   ///< positions or validity of the wrong size
  kNanPositions,       ///< a marker marked valid with a NaN or infinite coordinate;
                       ///< the marker is used as invalid, the frame goes on
  kStaleFrame,         ///< a duplicate or late frame (older than one already applied)
  kApplyFailed,        ///< the rig's `RemapStage` threw on a frame
  kCount
};

/// A short name of `reason` for logs ("wrong_marker_count").
std::string_view bad_input_name(BadInput reason);

/// The daemon. Construct it (binds every socket), call `run()` on one thread (it runs
/// the io_context on `worker_threads` threads and returns once stopped), call `stop()`
/// from anywhere, or send SIGINT/SIGTERM.
class Server {
 public:
  /// Binds the UDP and TCP sockets of `options` (port 0: ephemeral) and, when
  /// `options.state_directory` is set, reloads the registry saved there (rigs that do not
  /// load are logged and skipped).
  /// \throw boost::system::system_error when an address does not parse or a port cannot
  ///        be bound; facerelay::IoError when the state directory cannot be created.
  Server(ServerOptions options, RemapStageFactory factory);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// Runs the daemon until `stop()` (or a signal) and every pending operation has ended.
  /// Call once. `on_serving`, when given, is called once on one of the daemon's threads
  /// after every socket is bound and accepting/receiving has started (not at all when
  /// `stop()` came first); facerelayd prints its ports from it.
  void run(std::function<void()> on_serving = {});

  /// Graceful stop, from any thread, idempotent: closes the acceptor, the UDP socket and
  /// every session; `run()` returns when their pending operations have been cancelled.
  void stop();

  /// The ports actually bound (the ephemeral ones when 0 was asked for).
  std::uint16_t udp_port() const { return udp_port_; }
  std::uint16_t tcp_port() const { return tcp_port_; }
  /// The HTTP port of `GET /metrics`.
  std::uint16_t metrics_port() const { return metrics_port_; }

  /// How many inputs were dropped for `reason` since the start.
  std::uint64_t bad_input_count(BadInput reason) const;

  /// The counters a `GetStats` request returns. Thread-safe.
  v1::GetStatsResult stats() const;

  /// What `GET /metrics` answers, Prometheus text format 0.0.4. Thread-safe. Families:
  /// facerelay_uptime_seconds (gauge); facerelay_marker_frames_received_total{source_id};
  /// facerelay_vertex_frames_total{rig_id,rig} (frames applied);
  /// facerelay_drops_total{reason} (every `bad_input_name`, and "subscriber_queue");
  /// facerelay_subscriber_frames_sent_total, facerelay_subscriber_frames_dropped_total
  /// and facerelay_subscriber_queue_frames (gauge), each {subscriber,client};
  /// facerelay_stage_latency_seconds{stage} (histogram; stage "queue": ingest to apply
  /// start, "apply", "encode": one encoding of a vertex frame, "write": handed to a
  /// subscriber to written to its socket).
  std::string metrics_text() const;

 private:
  class Session;
  struct Rig;
  struct Description;
  struct MarkerSample;
  struct Source;
  struct CalibrationJoin;

  void do_accept();
  void do_receive();
  void do_await_signal();

  // Ingest; every function takes the ingest lock.
  void ingest_datagram(std::string_view bytes);
  void ingest_description(const v1::StreamDescription& description);
  void ingest_frame(const v1::MarkerFrame& frame);
  // Under the ingest lock: the frame checked against its source, or null (counted).
  std::shared_ptr<const MarkerSample> checked_sample(const v1::MarkerFrame& frame);

  // On the rig's strand.
  void process(Rig& rig, const MarkerSample& sample);
  void gather_markers(Rig& rig, const MarkerSample& sample);
  std::shared_ptr<const std::string> encode(Rig& rig, const MarkerSample& sample,
                                            const FrameOutput& output, v1::VertexEncoding encoding);

  // Control requests, on the requesting session's strand; `reply` is pre-filled with the
  // request id. calibrate_actor answers later (through the session), the others at once.
  void register_rig(const v1::RegisterRigRequest& request, v1::Reply& reply);
  void unregister_rig(const v1::UnregisterRigRequest& request, v1::Reply& reply);
  void list_rigs(v1::Reply& reply) const;
  void bind_source(const v1::BindSourceRequest& request, v1::Reply& reply);
  void subscribe(const std::shared_ptr<Session>& session, const v1::SubscribeRequest& request,
                 v1::Reply& reply);
  void unsubscribe(const Session& session, const std::vector<std::uint32_t>& rig_ids);
  bool calibrate_actor(const std::shared_ptr<Session>& session,
                       const v1::CalibrateActorRequest& request, v1::Reply& reply);

  std::shared_ptr<Rig> find_rig(std::uint32_t rig_id) const;

  // Persistence (no-ops without a state directory). `persist` applies `change` to the
  // rig's record and saves it, unless the rig was unregistered; it returns the error
  // (logged), empty on success.
  void restore_registry();
  std::string persist(Rig& rig, const std::function<void(state::v1::RigRecord&)>& change);
  void persist_next_rig_id(std::uint32_t next_rig_id);
  static std::shared_ptr<const MarkerSample> calibration_sample(
      const state::v1::Calibration& calibration);

  // Counts `reason` and logs `detail` unless the reason's rate limit holds it back.
  void report(BadInput reason, const std::string& detail);

  ServerOptions options_;
  RemapStageFactory factory_;
  std::chrono::steady_clock::time_point start_time_;

  boost::asio::io_context io_;
  // Serializes the acceptor, the UDP socket, the signal set and `stop()`.
  boost::asio::strand<boost::asio::io_context::executor_type> strand_;
  boost::asio::signal_set signals_;
  boost::asio::ip::tcp::acceptor acceptor_;
  boost::asio::ip::udp::socket udp_socket_;
  boost::asio::ip::udp::endpoint udp_sender_;
  std::vector<char> udp_buffer_;
  std::uint16_t udp_port_ = 0;
  std::uint16_t tcp_port_ = 0;
  std::uint16_t metrics_port_ = 0;
  std::unique_ptr<MetricsEndpoint> metrics_;
  LatencyHistogram queue_latency_;
  LatencyHistogram apply_latency_;
  LatencyHistogram encode_latency_;
  LatencyHistogram write_latency_;
  std::atomic<std::uint64_t> subscriber_queue_drops_{0};
  bool is_stopping_ = false;  // on strand_

  mutable std::mutex sessions_mutex_;
  std::vector<std::weak_ptr<Session>> sessions_;

  // The ingest lock guards the sources and the reassembler. Lock order: ingest, then
  // registry; never the other way round.
  mutable std::mutex ingest_mutex_;
  std::map<std::uint32_t, Source> sources_;
  wire::Reassembler reassembler_;
  std::string reassembled_;

  mutable std::mutex registry_mutex_;
  std::map<std::uint32_t, std::shared_ptr<Rig>> rigs_;
  std::uint32_t next_rig_id_ = 1;

  std::optional<RegistryStore> store_;
  std::mutex header_mutex_;
  std::uint32_t saved_next_rig_id_ = 0;  // under header_mutex_

  std::array<std::atomic<std::uint64_t>, static_cast<std::size_t>(BadInput::kCount)> bad_inputs_{};
  std::mutex log_mutex_;
  std::vector<RateLimiter> log_limiters_;
};

}  // namespace facerelay::server
