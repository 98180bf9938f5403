#pragma once
// The daemon as a NatNet client of an OptiTrack server (Motive): one marker source fed
// by the server's labeled markers, through the same Ingest as the daemon's own UDP and
// TCP sources, so bindings, calibration, plausibility and subscribers work unchanged.
//
// Handshake (proto/wire/natnet_packet.h has the packets): from its command socket
// (ephemeral port) the client sends NAT_CONNECT to the server's command port (1510) every
// second until a NAT_SERVERINFO answers, then NAT_REQUEST_MODELDEF until a NAT_MODELDEF
// answers, and NAT_KEEPALIVE every second after that. Unicast: the server sends its frames
// to the command socket (the address the client connected from), and a datagram there from
// any other address is dropped (natnet_foreign_sender). Multicast: a data socket bound to
// the data port (1511) joins the group (239.255.42.99); anyone on the group can send there.
//
// Frames: each NAT_FRAMEOFDATA, decoded in the server's NatNet version, becomes one
// MarkerFrame of the source: marker i is the mapping's entry i (natnet_mapping.h), taken
// from the labeled marker of its id, converted from metres to the mapping's unit; a marker
// missing from the frame or flagged occluded is invalid; one with a NaN or infinite
// coordinate is invalid too and counted (nan_positions), the frame goes on. The server's frame
// number is the frame's sequence, its timestamp `source_time_s`, its timecode the
// Timecode; the capture time is the datagram's arrival (CLOCK_REALTIME), so a subscriber's
// latency counts from the arrival of the datagram.
//
// Bad input: a datagram that is no NatNet packet, or not one of a supported version, is
// counted by reason (natnet_short, natnet_truncated, natnet_wrong_version,
// natnet_wrong_count, natnet_unknown_message, natnet_undescribed) and dropped; it never
// stops the client. The receive buffer is fixed (64 KiB, the largest UDP datagram).
//
// Staleness: a server that sent no frame for `stale_timeout` is marked stale (logged,
// facerelay_natnet_server_up 0) and the handshake restarts (NAT_CONNECT every second);
// its next frame marks it up again (logged), and its model definitions are asked again.
//
// Thread-safety: every handler runs on the client's strand; start() and stop() may be
// called from any thread; add_metrics() is thread-safe.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/natnet_packet.h"
#include "server/bad_input.h"
#include "server/ingest.h"
#include "server/metrics.h"
#include "server/natnet_mapping.h"

namespace facerelay::server {

/// How to reach the server, from ServerOptions (options.h documents each).
struct NatnetClientOptions {
  std::string server_address;  ///< the server's IP address
  std::uint16_t command_port = wire::natnet::kDefaultCommandPort;
  std::string local_address = "0.0.0.0";  ///< the sockets' address (and multicast interface)
  std::string multicast_group;            ///< empty: unicast
  std::uint16_t data_port = wire::natnet::kDefaultDataPort;  ///< multicast only; 0: ephemeral
  std::uint32_t source_id = 1000;
  std::chrono::milliseconds stale_timeout{1000};
  /// Between NAT_CONNECT, model definition requests and keep-alives.
  std::chrono::milliseconds command_interval{1000};
  NatnetMapping mapping;
};

class NatnetClient {
 public:
  /// Opens and binds the sockets (joins the multicast group).
  /// \throw boost::system::system_error when an address does not parse or a socket
  ///        cannot be bound or join the group.
  NatnetClient(boost::asio::io_context& io, NatnetClientOptions options, Ingest& ingest,
               BadInputCounters& bad_input);

  /// Starts receiving and the handshake.
  void start();
  /// Closes the sockets and the timer; pending handlers end.
  void stop();

  /// The command socket's local port (where a unicast server sends frames).
  std::uint16_t command_socket_port() const { return command_port_; }
  /// The data socket's local port (multicast), 0 in unicast.
  std::uint16_t data_socket_port() const { return data_port_; }

  /// Frames turned into marker frames (handed to ingest) since the start.
  std::uint64_t frames_in() const { return frames_in_.load(); }
  /// True while frames arrive within stale_timeout.
  bool is_up() const { return is_up_.load(); }

  /// facerelay_natnet_server_up (gauge), facerelay_natnet_frames_total,
  /// facerelay_natnet_stale_total (times the server went stale), each {server}.
  void add_metrics(MetricsText& metrics) const;

 private:
  void do_receive_command();
  void do_receive_data();
  void do_tick();
  void on_datagram(std::string_view bytes, const boost::asio::ip::udp::endpoint& sender,
                   bool is_command_socket);
  void on_server_info(std::string_view payload);
  void on_model_definitions(std::string_view payload);
  void on_frame(std::string_view payload, std::uint64_t arrival_ns);
  void send_command(const std::string& packet);
  void publish_description();
  void report(wire::natnet::DecodeStatus status, const std::string& what);

  NatnetClientOptions options_;
  Ingest& ingest_;
  BadInputCounters& bad_input_;
  std::string label_;  // "host:port", for logs and metrics

  boost::asio::strand<boost::asio::io_context::executor_type> strand_;
  boost::asio::ip::udp::endpoint server_;
  boost::asio::ip::udp::socket command_socket_;
  boost::asio::ip::udp::socket data_socket_;
  boost::asio::steady_timer timer_;
  std::uint16_t command_port_ = 0;
  std::uint16_t data_port_ = 0;
  bool is_stopped_ = false;  // on strand_

  // On strand_.
  std::vector<char> command_buffer_;
  std::vector<char> data_buffer_;
  boost::asio::ip::udp::endpoint command_sender_;
  boost::asio::ip::udp::endpoint data_sender_;
  std::optional<wire::natnet::Version> version_;
  bool has_definitions_ = false;
  bool has_logged_unmapped_ = false;  // the unmapped labeled ids of a frame, once per definitions
  std::uint32_t revision_ = 0;
  std::unordered_map<std::int32_t, std::size_t> index_of_id_;  // labeled id -> marker
  wire::natnet::FrameOfData frame_;                            // decoded into, reused
  v1::MarkerFrame marker_frame_;                               // built into, reused
  std::vector<float> positions_;
  std::vector<std::uint8_t> validity_;
  std::chrono::steady_clock::time_point last_frame_;
  std::chrono::steady_clock::time_point last_command_;

  std::atomic<bool> is_up_{false};
  std::atomic<std::uint64_t> frames_in_{0};
  std::atomic<std::uint64_t> stale_count_{0};
};

}  // namespace facerelay::server
