#pragma once
// facerelayd's server object, after Asio's http/server and Beast's chat-multi examples:
// it owns the io_context, the signal set, the UDP socket, the TCP acceptor and the
// HTTP endpoint, and wires the objects that do the work, each in its own file:
//
//   ingest.h        sockets' bytes to checked marker samples (reassembly, descriptions,
//                   units, sequence)
//   rig_channel.h   one rig's strand: gather, RemapStage, encode once, fan out
//   marker_forwarder.h  accepted marker frames to the connections that asked for them
//   session.h       one connection's protocol: envelopes, bounded queues, limits; its
//                   transports tcp_session.h (the TCP port) and websocket_session.h
//   http_endpoint.h the HTTP port: /metrics, /ws (WebSocket), the viewer's files
//   control.h       the control requests; actor_neutrals.h the actors' calibrations
//   rig_registry.h  the rigs by id and name, and the hand-off from ingest to the rigs
//   registry_writer.h  the state directory's writes and the rig loading, on a thread of
//                   their own, off the frame path
//   nats_bus.h      with --nats: marker and rig frames published on NATS, control
//                   requests that change nothing served there
//   cluster_node.h  with --nats-node: the rigs owned under leases, the shared state,
//                   takeovers; remote_source.h the frames of other nodes' sources
//
// The per-frame path reads ingest -> rig_channel -> session (and ingest ->
// marker_forwarder -> session for forwarded marker frames).
//
// Limits (ServerOptions, README "Security"): at most `max_connections` TCP connections;
// when all are taken, the oldest one that has not said Hello is closed to make room, and
// when all said Hello, the new one gets a RESOURCE_EXHAUSTED Reply and is closed (both
// counted as connection_limit); an accept that fails (no
// descriptor left) is retried after a backoff of 10 ms doubling to 1 s, its log line
// rate-limited; the sessions enforce the per-connection limits (session.h). WebSocket
// connections have a cap of their own, `max_websocket_connections` (one more is answered
// 503, counted as connection_limit), and the same limits per connection. Without a
// control token only loopback peers may send requests, and the daemon says so at start;
// binding a non-loopback address without a token is warned about.
//
// Errors. Construction (binding the sockets, reading the state directory) throws;
// afterwards nothing a peer sends throws: bad input is counted per `BadInput` reason and
// logged at a rate limit, and a request that cannot be served is answered with a status
// and a message naming the cause.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>

#include "proto/facerelay.pb.h"
#include "server/actor_neutrals.h"
#include "server/bad_input.h"
#include "server/control.h"
#include "server/http_endpoint.h"
#include "server/ingest.h"
#include "server/live_link_face_listener.h"
#include "server/marker_forwarder.h"
#include "server/natnet_client.h"
#include "server/options.h"
#include "server/registry_writer.h"
#include "server/remap_stage.h"
#include "server/rig_channel.h"
#include "server/rig_registry.h"
#include "server/session.h"
#include "server/static_files.h"

namespace facerelay::server {

class Session;
class NatsBus;
class RemoteSources;
class ClusterNode;

/// The daemon. Construct it (binds every socket), call `run()` on one thread (it runs
/// the io_context on `worker_threads` threads and returns once stopped), call `stop()`
/// from anywhere, or send SIGINT/SIGTERM.
class Server {
 public:
  /// Binds the UDP and TCP sockets of `options` (port 0: ephemeral) and, when
  /// `options.state_directory` is set, reloads the registry and the actors' neutrals saved
  /// there (rigs that do not load are logged and skipped).
  /// \throw boost::system::system_error when an address does not parse or a port cannot
  ///        be bound; facerelay::IoError when the state directory cannot be created or
  ///        the control token file cannot be read (or is empty).
  /// \param rig_file_check checks a rig file's header before it is copied from the rig
  ///        directory (core_rig_file_check for core's rigs); empty: no header check.
  Server(ServerOptions options, RemapStageFactory factory, RigFileCheck rig_file_check = {});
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
  /// The HTTP port: `GET /metrics`, `GET /ws`, the viewer.
  std::uint16_t metrics_port() const { return metrics_port_; }
  /// The Live Link Face port, 0 when `live_link_face_port` is off.
  std::uint16_t live_link_face_port() const {
    return live_link_face_ ? live_link_face_->port() : 0;
  }
  /// The Live Link Face listener, null when off.
  const LiveLinkFaceListener* live_link_face() const { return live_link_face_.get(); }

  /// Bytes of incomplete messages and waiting requests over every connection now.
  std::size_t buffered_bytes() const { return buffered_bytes_.load(); }
  /// TCP sessions alive now.
  std::size_t session_count() const;
  /// WebSocket sessions alive now.
  std::size_t websocket_count() const;
  /// (subscriber, source) pairs of marker forwarding now.
  std::size_t marker_subscription_count() const { return markers_.subscription_count(); }

  /// The NatNet client (`natnet_server` set), or null.
  const NatnetClient* natnet() const { return natnet_.get(); }

  /// How many inputs were dropped for `reason` since the start.
  std::uint64_t bad_input_count(BadInput reason) const { return bad_input_.count(reason); }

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
  /// subscriber to written to its socket; with the Live Link Face port, "live_link_face":
  /// datagram arrival to its frame handed to ingest) and the port's families
  /// (LiveLinkFaceListener::add_metrics).
  std::string metrics_text() const;

 private:
  void do_accept();
  // Takes an upgraded `/ws` connection unless max_websocket_connections are open.
  bool accept_websocket(boost::beast::tcp_stream& stream,
                        boost::beast::http::request<boost::beast::http::string_body>& request);
  void refuse_connection(boost::asio::ip::tcp::socket socket, std::size_t open);
  void do_receive();
  void do_await_signal();
  std::vector<std::shared_ptr<Session>> live_sessions() const;
  // With nats_node: the remote sources and the cluster node, wired to control_.
  void start_cluster();

  ServerOptions options_;
  std::chrono::steady_clock::time_point start_time_;
  SessionLimits limits_;
  std::atomic<std::size_t> buffered_bytes_{0};
  // Without a state directory: the private (0700) folder uploads are staged in, removed
  // with the server (also when a later member's construction throws).
  struct StagingFolder {
    std::filesystem::path path;
    ~StagingFolder();
  };
  StagingFolder staging_;

  BadInputCounters bad_input_;
  StageLatencies latencies_;
  std::atomic<std::uint64_t> subscriber_queue_drops_{0};

  boost::asio::io_context io_;
  RegistryWriter writer_;
  RigRegistry rigs_;
  MarkerForwarder markers_;
  ActorNeutrals neutrals_;
  Ingest ingest_;
  Control control_;

  // Serializes the acceptor, the UDP socket, the signal set and `stop()`.
  boost::asio::strand<boost::asio::io_context::executor_type> strand_;
  boost::asio::signal_set signals_;
  boost::asio::ip::tcp::acceptor acceptor_;
  boost::asio::steady_timer accept_timer_;  // the backoff after a failed accept
  std::chrono::milliseconds accept_backoff_{0};
  boost::asio::ip::udp::socket udp_socket_;
  boost::asio::ip::udp::endpoint udp_sender_;
  std::vector<char> udp_buffer_;
  std::uint16_t udp_port_ = 0;
  std::uint16_t tcp_port_ = 0;
  std::uint16_t metrics_port_ = 0;
  std::unique_ptr<HttpEndpoint> http_;
  std::unique_ptr<LiveLinkFaceListener> live_link_face_;  // null unless live_link_face_port
  std::unique_ptr<NatnetClient> natnet_;                  // with natnet_server; feeds ingest_
  bool is_stopping_ = false;                              // on strand_

  mutable std::mutex sessions_mutex_;
  std::vector<std::weak_ptr<Session>> sessions_;            // the TCP port's
  std::vector<std::weak_ptr<Session>> websocket_sessions_;  // the HTTP port's /ws
  bool is_closing_sessions_ = false;  // under sessions_mutex_: stop() came, no more sessions

  // With `nats` (nats_bus.h): set in the constructor, before the registry is restored and
  // before any frame; destroyed first (its control thread calls control_). Shared, so that
  // a build without libnats never needs its definition.
  std::shared_ptr<NatsBus> nats_;
  // With `nats_node` (cluster_node.h, remote_source.h): after nats_, whose connection they
  // use, so destroyed before it; the cluster node releases its rigs as it goes.
  std::shared_ptr<RemoteSources> remote_;
  std::shared_ptr<ClusterNode> cluster_;
};

}  // namespace facerelay::server
