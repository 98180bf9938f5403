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
// never dropped; the frame queue holds `queue_depth` frames of each subscribed rig and,
// when a rig's share is full, drops that rig's oldest frame (counted). Whatever is queued is
// written in one gathered write. TCP_NODELAY is set: a frame's last segment must not wait for the
// peer's delayed acknowledgement.
//
// Limits (SessionLimits, from ServerOptions): a message longer than max_message_size is
// allowed, up to max_upload_size, only on a connection that may send requests and only
// when its first bytes show a register_rig upload (upload_prefix.h); the bytes of
// incomplete messages and waiting requests count against one budget shared by every
// connection; queued replies are bounded per connection. A Hello must come within the
// handshake timeout, a started message must complete within the message timeout, and a
// connection that is no subscriber and has no request running is closed after the idle
// timeout without a byte. Each closing is counted by its BadInput reason.
//
// Access: requests need the control token in the Hello when the daemon has one, else a
// loopback peer; others are answered PERMISSION_DENIED (counted as unauthorized).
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
#include <boost/asio/steady_timer.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/framing.h"
#include "server/bad_input.h"
#include "server/rig_channel.h"
#include "server/subscriber.h"

namespace facerelay::server {

class Control;
class Ingest;

/// The per-connection limits, from ServerOptions (options.h documents each).
struct SessionLimits {
  std::size_t max_message_size = 1u << 20;
  std::size_t max_upload_size = 64u << 20;
  std::size_t max_buffered_bytes = 256u << 20;
  std::size_t max_reply_bytes = 16u << 20;
  std::chrono::milliseconds handshake_timeout{5000};
  std::chrono::milliseconds message_timeout{30000};
  std::chrono::milliseconds idle_timeout{600000};
  /// Empty: requests only from loopback peers.
  std::string control_token;
};

/// What every session shares with the daemon.
struct SessionContext {
  Ingest& ingest;
  Control& control;
  BadInputCounters& bad_input;
  StageLatencies& latencies;
  std::atomic<std::uint64_t>& subscriber_queue_drops;  ///< all sessions' frame drops
  std::size_t queue_depth;                             ///< frames queued per subscribed rig, >= 1
  const SessionLimits& limits;
  /// Bytes of incomplete messages and waiting requests of every session.
  std::atomic<std::size_t>& buffered_bytes;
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
  void deliver(std::uint32_t rig_id, std::shared_ptr<const std::string> frame) override;
  /// Queues a reply (never dropped). Thread-safe.
  void send_reply(v1::Reply reply);

  /// True until a Hello was welcomed. Thread-safe.
  bool is_handshaking() const { return !is_welcomed_.load(); }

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
    std::uint32_t rig_id = 0;
    std::shared_ptr<const std::string> bytes;
    std::chrono::steady_clock::time_point queued_at;
  };

  void do_read();
  void on_read(boost::system::error_code ec, std::size_t n);
  void do_tick();
  // Tracks the first bytes of the partial message after a read of `chunk`.
  void remember_head(std::string_view chunk, std::uint64_t chunk_start);
  // False when a message of `length` bytes whose first bytes are `head` is refused
  // (counted, the connection closing); `is_whole` when `head` is the whole message.
  bool allows_message(std::uint64_t length, std::string_view head, bool is_whole);
  void account_buffered();
  void refuse(BadInput reason, const std::string& detail);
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
  bool is_loopback_peer_ = false;
  std::vector<char> read_buffer_;
  wire::DelimitedDecoder decoder_;
  boost::asio::steady_timer timer_;

  // Only on the strand: the limits' state.
  std::chrono::steady_clock::time_point connected_at_;
  std::chrono::steady_clock::time_point last_read_at_;
  std::chrono::steady_clock::time_point message_started_at_;
  std::uint64_t stream_in_ = 0;   // bytes read
  std::uint64_t stream_out_ = 0;  // bytes of the whole messages decoded
  std::uint64_t head_start_ = 0;  // the stream offset of head_
  std::string head_;              // the partial message's first bytes (its length prefix on)
  bool is_head_allowed_ = false;  // the partial message was checked against the limits
  std::size_t pending_request_bytes_ = 0;
  std::size_t accounted_bytes_ = 0;  // this session's part of context_.buffered_bytes
  std::size_t reply_bytes_ = 0;      // queued and in-flight reply bytes
  std::size_t in_flight_reply_bytes_ = 0;
  bool may_control_ = false;

  // Only on the strand.
  std::deque<std::shared_ptr<const std::string>> control_;
  std::deque<QueuedFrame> frames_;
  std::vector<std::shared_ptr<const std::string>> in_flight_;
  std::vector<std::chrono::steady_clock::time_point> in_flight_frames_;
  std::deque<std::pair<v1::Request, std::size_t>> requests_;  // with its size in bytes
  bool is_request_running_ = false;
  bool is_writing_ = false;
  bool is_stopped_ = false;
  bool has_hello_ = false;
  bool is_closing_after_write_ = false;

  std::atomic<bool> is_subscriber_{false};
  std::atomic<bool> is_welcomed_{false};
  std::atomic<std::uint64_t> frames_sent_{0};
  std::atomic<std::uint64_t> frames_dropped_{0};
  std::atomic<std::size_t> queued_{0};
  mutable std::mutex name_mutex_;
  std::string client_name_;  // under name_mutex_
  std::string peer_label_;   // under name_mutex_
};

}  // namespace facerelay::server
