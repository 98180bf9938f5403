#pragma once
// facerelay-replay --natnet: a marker take served as an OptiTrack NatNet server (Motive)
// would serve it, unicast, so the daemon's NatNet client can be run without a stage.
//
// One UDP socket, the command port: it answers NAT_CONNECT with a server description
// (application "facerelay-replay", the NatNet version asked for on the command line),
// NAT_REQUEST_MODELDEF with one marker set (named `marker_set_name`) holding the take's
// markers in the take's order, and ignores keep-alives; frames of data go from that socket
// to the address the client connected from, as Motive's unicast does. The labeled marker
// of take marker k (from 0) has id 1 << 16 | (k + 1) (model 1, member k + 1), the
// numbering the daemon's mapping resolves stage names with; a marker the take lost in a
// frame is left out of that frame, as Motive leaves out a marker it did not see.
// Positions go out in metres.

#include <cstdint>
#include <random>
#include <string>

#include <netinet/in.h>

#include "core/take.h"
#include "proto/wire/natnet_packet.h"

namespace facerelay::replay {

struct NatnetTakeServerOptions {
  std::string host = "127.0.0.1";                          ///< the address the command socket binds
  std::uint16_t port = wire::natnet::kDefaultCommandPort;  ///< 0: ephemeral
  wire::natnet::Version version{4, 1, 0, 0};
  std::string marker_set_name = "face";
};

/// What the server sent and answered.
struct NatnetTakeServerCounters {
  std::uint64_t connects = 0;
  std::uint64_t model_requests = 0;
  std::uint64_t keep_alives = 0;
  std::uint64_t frames = 0;
  std::uint64_t garbage = 0;  ///< malformed datagrams sent (send_garbage)
};

class NatnetTakeServer {
 public:
  /// Binds the command socket.
  /// \throw std::runtime_error when the address does not parse or cannot be bound.
  NatnetTakeServer(const Take& take, NatnetTakeServerOptions options);
  ~NatnetTakeServer();
  NatnetTakeServer(const NatnetTakeServer&) = delete;
  NatnetTakeServer& operator=(const NatnetTakeServer&) = delete;

  /// The bound port.
  std::uint16_t port() const { return port_; }
  /// True once a client sent NAT_CONNECT.
  bool has_client() const { return has_client_; }

  /// Answers the requests that arrived, waiting at most `timeout_ms` for the first.
  void poll(int timeout_ms);

  /// Sends frame `f` of the take to the client as frame number `frame_number`, stamped
  /// `timestamp_s`. \pre has_client()
  void send_frame(std::size_t f, std::int32_t frame_number, double timestamp_s);

  /// Sends one malformed datagram drawn from `random`: short, truncated, of a wrong
  /// count, of an unknown message id, a server description of an unsupported version,
  /// random bytes, or a copy of the last frame with NaN coordinates (its frame number
  /// repeats the last one, so the daemon drops it as stale, never publishes it).
  /// \pre has_client() and a frame was sent
  void send_garbage(std::mt19937& random);

  const NatnetTakeServerCounters& counters() const { return counters_; }

 private:
  void send(const std::string& bytes);

  const Take& take_;
  NatnetTakeServerOptions options_;
  int socket_ = -1;
  std::uint16_t port_ = 0;
  bool has_client_ = false;
  sockaddr_in client_{};
  std::string last_frame_;  // the last frame's datagram, for send_garbage
  NatnetTakeServerCounters counters_;
  wire::natnet::FrameOfData frame_;
};

}  // namespace facerelay::replay
