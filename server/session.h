#pragma once
// One TCP connection: a controller, a TCP capture source and/or a subscriber, speaking
// length-delimited `Envelope`s (proto/facerelay.proto).
//
// Reading: envelopes are decoded as they arrive; descriptions and marker frames go to
// ingest at once, requests to `Control` one at a time, in order, so replies come back in
// the order of the requests (at most kMaxPendingRequests wait; more are refused with
// RESOURCE_EXHAUSTED). A Hello announcing another protocol version than this daemon's is
// answered with a Reply (request id 0, UNIMPLEMENTED, naming both versions) and the
// connection is closed.
//
// Writing: replies and the rigs' frames wait in two queues; replies go first and are
// never dropped; the frame queue holds `queue_depth` frames and drops the oldest when
// full (counted). Whatever is queued is written in one gathered write. TCP_NODELAY is set:
// a frame's last segment must not wait for the peer's delayed acknowledgement.
//
// Everything but the thread-safe entry points runs on the socket's strand.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <boost/asio/ip/tcp.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/framing.h"
#include "server/bad_input.h"
#include "server/rig_channel.h"
#include "server/subscriber.h"

namespace facerelay::server {

class Control;
class Ingest;

/// What every session shares with the daemon.
struct SessionContext {
  Ingest& ingest;
  Control& control;
  BadInputCounters& bad_input;
  StageLatencies& latencies;
  std::atomic<std::uint64_t>& subscriber_queue_drops;  ///< all sessions' frame drops
  std::size_t queue_depth;                             ///< frames per subscriber, >= 1
};

class Session final : public Subscriber, public std::enable_shared_from_this<Session> {
 public:
  /// Requests waiting for their turn, beyond which a request is refused.
  static constexpr std::size_t kMaxPendingRequests = 64;
  /// Buffers gathered into one write.
  static constexpr std::size_t kMaxGatheredWrites = 16;

  Session(boost::asio::ip::tcp::socket socket, SessionContext context);

  /// Starts reading, on the socket's strand.
  void start();
  /// Closes the connection. Thread-safe; idempotent.
  void stop();

  /// Queues a frame's wire bytes, dropping the oldest queued frame when full. Thread-safe.
  void deliver(std::shared_ptr<const std::string> frame) override;
  /// Queues a reply (never dropped). Thread-safe.
  void send_reply(v1::Reply reply);

  /// True once a subscription was accepted. Thread-safe.
  bool is_subscriber() const { return is_subscriber_.load(); }
  void mark_subscriber() { is_subscriber_.store(true); }
  /// Thread-safe.
  v1::SubscriberStats stats() const;
  /// The labels of this subscriber's metrics, `subscriber="...",client="..."`.
  std::string metric_labels() const;
  /// Frames waiting in the queue now.
  std::size_t queued() const { return queued_.load(std::memory_order_relaxed); }

 private:
  struct QueuedFrame {
    std::shared_ptr<const std::string> bytes;
    std::chrono::steady_clock::time_point queued_at;
  };

  void do_read();
  void on_read(boost::system::error_code ec, std::size_t n);
  void handle(const v1::Envelope& envelope);
  void handle_hello(const v1::Hello& hello);
  void queue_request(const v1::Request& request);
  void run_next_request();
  void queue_control(std::shared_ptr<const std::string> bytes);
  void do_write();
  void fail(boost::system::error_code ec, const char* what);
  void close();

  boost::asio::ip::tcp::socket socket_;  // its executor is this session's strand
  SessionContext context_;
  std::string peer_;
  std::vector<char> read_buffer_;
  wire::DelimitedDecoder decoder_;

  // Only on the strand.
  std::deque<std::shared_ptr<const std::string>> control_;
  std::deque<QueuedFrame> frames_;
  std::vector<std::shared_ptr<const std::string>> in_flight_;
  std::vector<std::chrono::steady_clock::time_point> in_flight_frames_;
  std::deque<v1::Request> requests_;
  bool is_request_running_ = false;
  bool is_writing_ = false;
  bool is_stopped_ = false;
  bool has_hello_ = false;
  bool is_closing_after_write_ = false;

  std::atomic<bool> is_subscriber_{false};
  std::atomic<std::uint64_t> frames_sent_{0};
  std::atomic<std::uint64_t> frames_dropped_{0};
  std::atomic<std::size_t> queued_{0};
  mutable std::mutex name_mutex_;
  std::string client_name_;  // under name_mutex_
  std::string peer_label_;   // under name_mutex_
};

}  // namespace facerelay::server
