#pragma once
// One client connection's protocol, whatever carries its bytes: a controller, a capture
// source and/or a subscriber speaking `Envelope`s (proto/facerelay.proto). The transports
// derive from it: TcpSession (tcp_session.h, varint-delimited envelopes on a TCP stream)
// and WebSocketSession (websocket_session.h, one envelope per binary WebSocket message on
// the HTTP port's `/ws`). This class is what they share; they only move bytes.
//
// Reading: the transport hands over each whole message (`on_message`); descriptions and
// marker frames go to ingest at once, requests to `Control` one at a time, in order, so
// replies come back in the order of the requests (at most kMaxPendingRequests wait; more
// are refused with RESOURCE_EXHAUSTED). A Hello announcing another protocol version than
// this daemon's is answered with a Reply (request id 0, UNIMPLEMENTED, naming both
// versions) and the connection is closed.
//
// Writing: replies and the queued frames wait in two queues; replies go first and are
// never dropped; the frame queue holds `queue_depth` frames of each share (a subscribed
// rig's vertex frames, or a forwarded source's marker frames, marker_forwarder.h) and,
// when a share is full, drops that share's oldest frame (counted). A source's
// StreamDescription is queued in the frame queue in order but never dropped; a newer one
// replaces what its share still holds. Whatever is queued goes to the transport in one
// write of up to kMaxGatheredWrites messages.
//
// Flow control (SubscribeRequest.frames_in_flight, frame_credits.h): a rig share with a
// limit holds one frame, the newest (a newer one supersedes it, counted apart from the
// drops), and sends it only while fewer than the limit are unacknowledged; a `FrameAck`
// gives credit back. A client that never acknowledges stalls only its own shares.
//
// Limits (SessionLimits, from ServerOptions): a message longer than max_message_size is
// allowed, up to max_upload_size, only on a connection that may send requests and only
// when its first bytes show a register_rig upload (upload_prefix.h); the bytes of
// incomplete messages and waiting requests count against one budget shared by every
// connection; queued replies are bounded per connection. A Hello must come within the
// handshake timeout, a started message must complete within the message timeout, a
// write must complete within the message timeout too (a peer that never reads), and a
// connection that is no subscriber and has no request running is closed after the idle
// timeout without a byte. Each closing is counted by its BadInput reason.
//
// Access: requests need the control token in the Hello when the daemon has one, else a
// loopback peer; others are answered PERMISSION_DENIED (counted as unauthorized).
//
// Everything but the thread-safe entry points runs on the connection's strand.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include <boost/asio/any_io_executor.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/framing.h"
#include "server/bad_input.h"
#include "server/frame_credits.h"
#include "server/marker_forwarder.h"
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
  std::size_t queue_depth;                             ///< frames queued per share, >= 1
  const SessionLimits& limits;
  /// Bytes of incomplete messages and waiting requests of every session.
  std::atomic<std::size_t>& buffered_bytes;
};

class Session : public Subscriber,
                public MarkerSubscriber,
                public std::enable_shared_from_this<Session> {
 public:
  /// Requests waiting for their turn, beyond which a request is refused.
  static constexpr std::size_t kMaxPendingRequests = 64;
  /// Messages handed to the transport in one write.
  static constexpr std::size_t kMaxGatheredWrites = 16;

  ~Session() override = default;
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  /// Starts the transport and the timeouts, on the strand.
  void start();
  /// Closes the connection. Thread-safe; idempotent.
  void stop();

  /// Queues a rig's frame (delimited wire bytes), dropping the rig's oldest queued frame
  /// when its share is full. Thread-safe.
  void deliver(std::uint32_t rig_id, std::shared_ptr<const std::string> frame) override;
  /// Queues a source's marker frame, after its description when one is given. Thread-safe.
  void deliver_markers(std::uint32_t source_id, std::shared_ptr<const std::string> description,
                       std::shared_ptr<const std::string> frame) override;
  /// Queues a reply (never dropped; one larger than max_reply_bytes is answered
  /// RESOURCE_EXHAUSTED instead, counted as reply_too_large). Thread-safe.
  void send_reply(v1::Reply reply);
  /// Sets the flow control of these rigs' shares (0: none), before their frames come.
  /// Thread-safe.
  void set_frames_in_flight(std::vector<std::uint32_t> rig_ids, std::uint32_t frames_in_flight);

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

 protected:
  /// `strand` is the executor of the transport's socket.
  Session(boost::asio::any_io_executor strand, SessionContext context);

  // The transport's part, on the strand.

  /// Starts reading (after a handshake of its own, if any). The peer is set before.
  virtual void begin() = 0;
  /// Writes `messages` (each a delimited envelope, kept alive by the caller until done)
  /// in order, then calls `on_written`.
  virtual void write(const std::vector<std::shared_ptr<const std::string>>& messages) = 0;
  /// Frees what the transport holds and closes the socket, at once.
  virtual void close_transport() = 0;
  /// Bytes of the message being read now (0 between messages).
  virtual std::size_t partial_message_bytes() const = 0;
  /// The peer's address and port, read before `begin`.
  virtual boost::asio::ip::tcp::endpoint remote_endpoint(boost::system::error_code& ec) const = 0;
  /// "session" or "websocket", for the logs.
  virtual const char* kind() const = 0;

  // For the transport, on the strand.

  /// What the limits say of a message of `length` bytes whose first bytes are `head`.
  enum class SizeCheck { kAllowed, kUndecided, kRefused };
  /// kRefused is counted and closes the connection; kUndecided (not `is_whole`) waits for
  /// more of the head to tell an upload.
  SizeCheck check_size(std::uint64_t length, std::string_view head, bool is_whole);
  /// Handles one whole serialized Envelope; false (counted) when it does not parse.
  bool on_message(std::string_view bytes);
  /// Called after every read of `n` bytes.
  void on_bytes_read();
  /// Called when the first bytes of a new message arrived.
  void on_message_started() { message_started_at_ = last_read_at_; }
  /// Called when `write` is done.
  void on_written(boost::system::error_code ec);
  /// Recounts this session's part of the shared buffer budget (may close the connection).
  void account_buffered();
  /// Counts `reason`, logs `detail` and closes.
  /// `reply`, or RESOURCE_EXHAUSTED with the same request id when it alone is larger
  /// than max_reply_bytes (a mesh or rest poses of a huge rig): counted, and the
  /// connection stays open.
  v1::Reply bounded(v1::Reply reply) const;
  void refuse(BadInput reason, const std::string& detail);
  /// Closes, logging `ec` unless it is a cancellation or the peer's close.
  void fail(boost::system::error_code ec, const char* what);
  void close();
  /// False once closed or closing after the last write: stop reading.
  bool is_reading() const { return !is_stopped_ && !is_closing_after_write_; }
  bool is_stopped() const { return is_stopped_; }
  const std::string& peer() const { return peer_; }
  const SessionContext& context() const { return context_; }

 private:
  struct QueuedFrame {
    std::uint64_t share = 0;  // a rig id, or kMarkerShare | source id
    std::shared_ptr<const std::string> bytes;
    std::chrono::steady_clock::time_point queued_at;
    bool is_vertex_frame = true;  // counted as sent, timed as written
    bool is_droppable = true;     // false for a description
  };
  static constexpr std::uint64_t kMarkerShare = std::uint64_t{1} << 32;

  void enqueue(std::uint64_t share, std::shared_ptr<const std::string> bytes, bool is_vertex_frame,
               std::chrono::steady_clock::time_point queued_at);
  void do_tick();
  void handle(const v1::Envelope& envelope);
  void handle_hello(const v1::Hello& hello);
  void handle_frame_ack(const v1::FrameAck& ack);
  void queue_request(const v1::Request& request);
  void run_next_request();
  void queue_control(std::shared_ptr<const std::string> bytes);
  void do_write();

  SessionContext context_;
  std::string peer_;
  bool is_loopback_peer_ = false;
  boost::asio::steady_timer timer_;

  // Only on the strand: the limits' state.
  std::chrono::steady_clock::time_point connected_at_;
  std::chrono::steady_clock::time_point last_read_at_;
  std::chrono::steady_clock::time_point message_started_at_;
  std::chrono::steady_clock::time_point write_started_at_;
  std::size_t pending_request_bytes_ = 0;
  std::size_t accounted_bytes_ = 0;  // this session's part of context_.buffered_bytes
  std::size_t reply_bytes_ = 0;      // queued and in-flight reply bytes
  std::size_t in_flight_reply_bytes_ = 0;
  bool may_control_ = false;

  // Only on the strand.
  std::deque<std::shared_ptr<const std::string>> control_;
  std::deque<QueuedFrame> frames_;
  FrameCredits credits_;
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
  std::atomic<std::uint64_t> frames_superseded_{0};
  std::atomic<std::size_t> queued_{0};
  mutable std::mutex name_mutex_;
  std::string client_name_;  // under name_mutex_
  std::string peer_label_;   // under name_mutex_
};

}  // namespace facerelay::server
