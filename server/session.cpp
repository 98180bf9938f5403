#include "server/session.h"

#include <algorithm>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/post.hpp>

#include "server/control.h"
#include "server/control_access.h"
#include "server/ingest.h"
#include "server/upload_prefix.h"

namespace facerelay::server {

namespace asio = boost::asio;
using boost::asio::ip::tcp;
using boost::system::error_code;

namespace {

constexpr std::string_view kServerName = "facerelayd";

std::shared_ptr<const std::string> serialized(const v1::Envelope& envelope) {
  auto bytes = std::make_shared<std::string>();
  wire::append_delimited(envelope, *bytes);
  return bytes;
}

}  // namespace

Session::Session(asio::any_io_executor strand, SessionContext context)
    : context_(context), timer_(std::move(strand)) {
  context_.queue_depth = std::max<std::size_t>(context_.queue_depth, 1);
  connected_at_ = last_read_at_ = std::chrono::steady_clock::now();
}

void Session::start() {
  asio::post(timer_.get_executor(), [self = shared_from_this()] {
    error_code ec;
    const tcp::endpoint peer = self->remote_endpoint(ec);
    self->peer_ = ec ? std::string("unknown peer")
                     : peer.address().to_string() + ":" + std::to_string(peer.port());
    self->is_loopback_peer_ = !ec && is_loopback_peer(peer.address());
    {
      std::lock_guard lock(self->name_mutex_);
      self->peer_label_ = self->peer_;
    }
    spdlog::info("{} {}: connected", self->kind(), self->peer_);
    self->begin();
    self->do_tick();
  });
}

void Session::stop() {
  asio::post(timer_.get_executor(), [self = shared_from_this()] { self->close(); });
}

void Session::deliver(std::uint32_t rig_id, std::shared_ptr<const std::string> frame) {
  const auto queued_at = std::chrono::steady_clock::now();
  asio::post(timer_.get_executor(),
             [self = shared_from_this(), rig_id, frame = std::move(frame), queued_at]() mutable {
               if (self->is_stopped_) return;
               self->enqueue(rig_id, std::move(frame), true, queued_at);
               if (!self->is_writing_) self->do_write();
             });
}

void Session::deliver_markers(std::uint32_t source_id,
                              std::shared_ptr<const std::string> description,
                              std::shared_ptr<const std::string> frame) {
  const auto queued_at = std::chrono::steady_clock::now();
  asio::post(timer_.get_executor(), [self = shared_from_this(), source_id,
                                     description = std::move(description), frame = std::move(frame),
                                     queued_at]() mutable {
    if (self->is_stopped_) return;
    const std::uint64_t share = kMarkerShare | source_id;
    if (description) {
      // A new description: what the share still holds belongs to the old one. Dropping
      // it keeps the share bounded (one description, queue_depth frames).
      const auto dropped = std::erase_if(self->frames_, [share](const QueuedFrame& f) {
        return f.share == share && f.is_droppable;
      });
      std::erase_if(self->frames_, [share](const QueuedFrame& f) { return f.share == share; });
      self->frames_dropped_.fetch_add(dropped, std::memory_order_relaxed);
      self->context_.subscriber_queue_drops.fetch_add(dropped, std::memory_order_relaxed);
      self->frames_.push_back({share, std::move(description), queued_at, false, false});
    }
    self->enqueue(share, std::move(frame), false, queued_at);
    if (!self->is_writing_) self->do_write();
  });
}

// Each share has `queue_depth` places: a subscriber of many rigs loses nothing when each
// rig's frame arrives in the same instant, and a slow one drops the oldest frame of the
// share that overflowed. A flow-controlled share has one place: the newest frame.
void Session::enqueue(std::uint64_t share, std::shared_ptr<const std::string> bytes,
                      bool is_vertex_frame, std::chrono::steady_clock::time_point queued_at) {
  const auto of_share = [share](const QueuedFrame& f) {
    return f.share == share && f.is_droppable;
  };
  const bool is_controlled = credits_.is_controlled(share);
  const std::size_t depth = is_controlled ? 1 : context_.queue_depth;
  if (static_cast<std::size_t>(std::count_if(frames_.begin(), frames_.end(), of_share)) >= depth) {
    frames_.erase(std::find_if(frames_.begin(), frames_.end(), of_share));
    if (is_controlled) {
      frames_superseded_.fetch_add(1, std::memory_order_relaxed);
    } else {
      frames_dropped_.fetch_add(1, std::memory_order_relaxed);
      context_.subscriber_queue_drops.fetch_add(1, std::memory_order_relaxed);
    }
  }
  frames_.push_back({share, std::move(bytes), queued_at, is_vertex_frame, true});
  queued_.store(frames_.size(), std::memory_order_relaxed);
}

v1::Reply Session::bounded(v1::Reply reply) const {
  // The envelope's field tag and length and the delimiting varint: 16 bytes at most.
  constexpr std::size_t kFramingBytes = 16;
  const std::size_t size = reply.ByteSizeLong();
  const std::size_t limit = context_.limits.max_reply_bytes;
  if (size + kFramingBytes <= limit) return reply;
  const std::string what = "the reply of " + std::to_string(size) + " bytes is larger than max_reply_bytes " +
                           std::to_string(limit) + " (facerelayd --max-reply-bytes)";
  context_.bad_input.report(BadInput::kReplyTooLarge, std::string(kind()) + " " + peer_ + ": " + what);
  v1::Reply refusal;
  refusal.set_request_id(reply.request_id());
  refusal.set_status(v1::STATUS_CODE_RESOURCE_EXHAUSTED);
  refusal.set_message(what);
  return refusal;
}

void Session::send_reply(v1::Reply reply) {
  v1::Envelope envelope;
  *envelope.mutable_reply() = bounded(std::move(reply));
  asio::post(timer_.get_executor(), [self = shared_from_this(), bytes = serialized(envelope)] {
    self->queue_control(bytes);
  });
}

void Session::set_frames_in_flight(std::vector<std::uint32_t> rig_ids,
                                   std::uint32_t frames_in_flight) {
  asio::post(timer_.get_executor(),
             [self = shared_from_this(), rig_ids = std::move(rig_ids), frames_in_flight] {
               for (const std::uint32_t rig_id : rig_ids) {
                 self->credits_.set_limit(rig_id, frames_in_flight);
               }
               if (!self->is_writing_) self->do_write();
             });
}

v1::SubscriberStats Session::stats() const {
  v1::SubscriberStats stats;
  {
    std::lock_guard lock(name_mutex_);
    stats.set_client_name(client_name_);
  }
  stats.set_frames_sent(frames_sent_.load(std::memory_order_relaxed));
  stats.set_frames_dropped(frames_dropped_.load(std::memory_order_relaxed));
  stats.set_frames_superseded(frames_superseded_.load(std::memory_order_relaxed));
  stats.set_queue_depth(static_cast<std::uint32_t>(context_.queue_depth));
  return stats;
}

std::string Session::metric_labels() const {
  std::lock_guard lock(name_mutex_);
  return MetricsText::label("subscriber", peer_label_) + "," +
         MetricsText::label("client", client_name_);
}

void Session::on_bytes_read() { last_read_at_ = std::chrono::steady_clock::now(); }

bool Session::on_message(std::string_view bytes) {
  v1::Envelope envelope;
  if (!envelope.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    context_.bad_input.report(BadInput::kMalformedEnvelope, std::string(kind()) + " " + peer_ +
                                                                ": a " +
                                                                std::to_string(bytes.size()) +
                                                                "-byte message is not an Envelope");
    return false;
  }
  handle(envelope);
  return true;
}

Session::SizeCheck Session::check_size(std::uint64_t length, std::string_view head, bool is_whole) {
  if (length <= context_.limits.max_message_size) return SizeCheck::kAllowed;
  const std::string what = std::string(kind()) + " " + peer_ + ": a message of " +
                           std::to_string(length) + " bytes, over max_message_size " +
                           std::to_string(context_.limits.max_message_size);
  if (!may_control_) {
    refuse(BadInput::kMessageTooLarge, what + " (only uploads by a controller may be), closing");
    return SizeCheck::kRefused;
  }
  if (length > context_.limits.max_upload_size) {
    refuse(BadInput::kMessageTooLarge, what + " and max_upload_size " +
                                           std::to_string(context_.limits.max_upload_size) +
                                           ", closing");
    return SizeCheck::kRefused;
  }
  switch (upload_prefix(head)) {
    case UploadPrefix::kUpload:
      return SizeCheck::kAllowed;
    case UploadPrefix::kNeedMore:
      if (!is_whole && head.size() < kUploadPrefixSize) return SizeCheck::kUndecided;
      [[fallthrough]];
    case UploadPrefix::kNotUpload:
      break;
  }
  refuse(BadInput::kMessageTooLarge, what + ", and it is no register_rig upload, closing");
  return SizeCheck::kRefused;
}

void Session::account_buffered() {
  const std::size_t mine = partial_message_bytes() + pending_request_bytes_;
  if (mine >= accounted_bytes_) {
    context_.buffered_bytes.fetch_add(mine - accounted_bytes_);
  } else {
    context_.buffered_bytes.fetch_sub(accounted_bytes_ - mine);
  }
  const bool has_grown = mine > accounted_bytes_;
  accounted_bytes_ = mine;
  const std::size_t total = context_.buffered_bytes.load();
  if (has_grown && total > context_.limits.max_buffered_bytes) {
    refuse(BadInput::kBufferBudget,
           std::string(kind()) + " " + peer_ + ": " + std::to_string(total) +
               " bytes of incomplete messages and waiting requests over all connections, over "
               "max_buffered_bytes " +
               std::to_string(context_.limits.max_buffered_bytes) + "; closing this one (" +
               std::to_string(mine) + " bytes)");
  }
}

void Session::refuse(BadInput reason, const std::string& detail) {
  context_.bad_input.report(reason, detail);
  close();
}

// One tick per quarter of the shortest timeout (at least 10 ms, at most 1 s).
void Session::do_tick() {
  const auto shortest = std::min({context_.limits.handshake_timeout,
                                  context_.limits.message_timeout, context_.limits.idle_timeout});
  const auto tick = std::clamp<std::chrono::milliseconds>(
      shortest / 4, std::chrono::milliseconds(10), std::chrono::milliseconds(1000));
  timer_.expires_after(tick);
  timer_.async_wait([self = shared_from_this()](error_code ec) {
    if (ec || self->is_stopped_) return;
    const auto now = std::chrono::steady_clock::now();
    const auto ms = [](auto d) {
      return std::to_string(std::chrono::duration_cast<std::chrono::milliseconds>(d).count());
    };
    const SessionLimits& limits = self->context_.limits;
    const std::string who = std::string(self->kind()) + " " + self->peer_;
    if (!self->has_hello_ && now - self->connected_at_ >= limits.handshake_timeout) {
      return self->refuse(
          BadInput::kHandshakeTimeout,
          who + ": no Hello within " + ms(limits.handshake_timeout) + " ms, closing");
    }
    const std::size_t partial = self->partial_message_bytes();
    if (partial > 0 && now - self->message_started_at_ >= limits.message_timeout) {
      return self->refuse(BadInput::kMessageTimeout,
                          who + ": a message begun " + ms(now - self->message_started_at_) +
                              " ms ago is still incomplete (" + std::to_string(partial) +
                              " bytes), closing");
    }
    if (self->is_writing_ && now - self->write_started_at_ >= limits.message_timeout) {
      return self->refuse(BadInput::kWriteTimeout,
                          who + ": a write begun " + ms(now - self->write_started_at_) +
                              " ms ago is not done (the peer does not read), closing");
    }
    const bool is_busy = self->is_request_running_ || self->is_subscriber();
    if (!is_busy) {
      if (now - self->last_read_at_ >= limits.idle_timeout) {
        return self->refuse(
            BadInput::kIdleTimeout,
            who + ": nothing for " + ms(now - self->last_read_at_) + " ms, closing");
      }
    } else {
      self->last_read_at_ = std::max(self->last_read_at_, now - limits.idle_timeout / 2);
    }
    self->do_tick();
  });
}

void Session::handle(const v1::Envelope& envelope) {
  switch (envelope.content_case()) {
    case v1::Envelope::kHello:
      return handle_hello(envelope.hello());
    case v1::Envelope::kRequest:
      return queue_request(envelope.request());
    case v1::Envelope::kStreamDescription:
      return context_.ingest.description(envelope.stream_description());
    case v1::Envelope::kMarkerFrame:
      return context_.ingest.frame(envelope.marker_frame());
    case v1::Envelope::kFrameAck:
      return handle_frame_ack(envelope.frame_ack());
    default:
      return context_.bad_input.report(BadInput::kMalformedEnvelope,
                                       std::string(kind()) + " " + peer_ +
                                           ": unexpected envelope content " +
                                           std::to_string(envelope.content_case()));
  }
}

void Session::handle_hello(const v1::Hello& hello) {
  {
    std::lock_guard lock(name_mutex_);
    client_name_ = hello.client_name();
  }
  if (hello.protocol_version() != wire::kProtocolVersion) {
    const std::string message =
        "hello: this daemon speaks protocol version " + std::to_string(wire::kProtocolVersion) +
        " only, the client '" + hello.client_name() + "' announced version " +
        std::to_string(hello.protocol_version()) + "; closing the connection";
    context_.bad_input.report(BadInput::kUnsupportedProtocol,
                              std::string(kind()) + " " + peer_ + ": " + message);
    v1::Envelope refusal;
    refusal.mutable_reply()->set_request_id(0);
    refusal.mutable_reply()->set_status(v1::STATUS_CODE_UNIMPLEMENTED);
    refusal.mutable_reply()->set_message(message);
    is_closing_after_write_ = true;
    queue_control(serialized(refusal));
    return;
  }
  const ControlAccess access =
      control_access(context_.limits.control_token, hello.control_token(), is_loopback_peer_);
  if (access == ControlAccess::kWrongToken) {
    const std::string message = "hello: the control token of the client '" + hello.client_name() +
                                "' is wrong; closing the connection";
    context_.bad_input.report(BadInput::kUnauthorized,
                              std::string(kind()) + " " + peer_ + ": " + message);
    v1::Envelope refusal;
    refusal.mutable_reply()->set_request_id(0);
    refusal.mutable_reply()->set_status(v1::STATUS_CODE_PERMISSION_DENIED);
    refusal.mutable_reply()->set_message(message);
    is_closing_after_write_ = true;
    queue_control(serialized(refusal));
    return;
  }
  has_hello_ = true;
  is_welcomed_.store(true);
  may_control_ = access == ControlAccess::kControl;
  v1::Envelope welcome;
  welcome.mutable_welcome()->set_protocol_version(wire::kProtocolVersion);
  welcome.mutable_welcome()->set_server_name(std::string(kServerName));
  welcome.mutable_welcome()->set_max_message_size(static_cast<std::uint32_t>(
      may_control_ ? std::max(context_.limits.max_upload_size, context_.limits.max_message_size)
                   : context_.limits.max_message_size));
  queue_control(serialized(welcome));
}

void Session::handle_frame_ack(const v1::FrameAck& ack) {
  if (!credits_.acknowledge(ack.rig_id(), ack.frame_count())) {
    return context_.bad_input.report(BadInput::kStrayFrameAck,
                                     std::string(kind()) + " " + peer_ + ": a FrameAck of rig " +
                                         std::to_string(ack.rig_id()) +
                                         ", which this connection does not subscribe to with "
                                         "frames_in_flight");
  }
  if (!is_writing_) do_write();
}

void Session::queue_request(const v1::Request& request) {
  if (!has_hello_) {
    v1::Reply reply;
    reply.set_request_id(request.request_id());
    reply.set_status(v1::STATUS_CODE_FAILED_PRECONDITION);
    reply.set_message("request " + std::to_string(request.request_id()) + ": send Hello first");
    return send_reply(std::move(reply));
  }
  if (!may_control_) {
    v1::Reply reply;
    reply.set_request_id(request.request_id());
    reply.set_status(v1::STATUS_CODE_PERMISSION_DENIED);
    reply.set_message("request " + std::to_string(request.request_id()) + ": " +
                      (context_.limits.control_token.empty()
                           ? "this daemon serves requests from loopback peers only"
                           : "the Hello did not carry the daemon's control token"));
    context_.bad_input.report(BadInput::kUnauthorized,
                              std::string(kind()) + " " + peer_ + ": " + reply.message());
    return send_reply(std::move(reply));
  }
  if (requests_.size() >= kMaxPendingRequests) {
    v1::Reply reply;
    reply.set_request_id(request.request_id());
    reply.set_status(v1::STATUS_CODE_RESOURCE_EXHAUSTED);
    reply.set_message("request " + std::to_string(request.request_id()) + ": " +
                      std::to_string(kMaxPendingRequests) +
                      " requests of this connection already wait for their reply");
    return send_reply(std::move(reply));
  }
  const std::size_t size = request.ByteSizeLong();
  requests_.emplace_back(request, size);
  pending_request_bytes_ += size;
  if (!is_request_running_) run_next_request();
}

void Session::run_next_request() {
  if (requests_.empty() || is_stopped_) {
    is_request_running_ = false;
    return;
  }
  is_request_running_ = true;
  const v1::Request request = std::move(requests_.front().first);
  pending_request_bytes_ -= requests_.front().second;
  requests_.pop_front();
  account_buffered();
  context_.control.handle(
      shared_from_this(), request, [self = shared_from_this()](v1::Reply reply) {
        // Any thread: the reply is queued first, then the next request starts, both on the strand.
        v1::Envelope envelope;
        *envelope.mutable_reply() = self->bounded(std::move(reply));
        asio::post(self->timer_.get_executor(), [self, bytes = serialized(envelope)] {
          self->queue_control(bytes);
          self->run_next_request();
        });
      });
}

void Session::queue_control(std::shared_ptr<const std::string> bytes) {
  if (is_stopped_) return;
  reply_bytes_ += bytes->size();
  if (reply_bytes_ > context_.limits.max_reply_bytes) {
    return refuse(BadInput::kReplyBacklog,
                  std::string(kind()) + " " + peer_ + ": " + std::to_string(reply_bytes_) +
                      " reply bytes unread, over max_reply_bytes " +
                      std::to_string(context_.limits.max_reply_bytes) + ", closing");
  }
  control_.push_back(std::move(bytes));
  if (!is_writing_) do_write();
}

// Replies first: they are never dropped and never wait behind a backlog of frames.
void Session::do_write() {
  in_flight_.clear();
  in_flight_frames_.clear();
  in_flight_reply_bytes_ = 0;
  while (!control_.empty() && in_flight_.size() < kMaxGatheredWrites) {
    in_flight_reply_bytes_ += control_.front()->size();
    in_flight_.push_back(std::move(control_.front()));
    control_.pop_front();
  }
  for (auto it = frames_.begin(); it != frames_.end() && in_flight_.size() < kMaxGatheredWrites;) {
    if (credits_.is_blocked(it->share)) {
      ++it;  // waits for a FrameAck; the shares behind it go on
      continue;
    }
    credits_.on_sent(it->share);
    in_flight_.push_back(std::move(it->bytes));
    if (it->is_vertex_frame) in_flight_frames_.push_back(it->queued_at);
    it = frames_.erase(it);
  }
  queued_.store(frames_.size(), std::memory_order_relaxed);
  if (in_flight_.empty()) {
    is_writing_ = false;
    if (is_closing_after_write_) close();
    return;
  }
  is_writing_ = true;
  write_started_at_ = std::chrono::steady_clock::now();
  write(in_flight_);
}

void Session::on_written(error_code ec) {
  if (ec) return fail(ec, "write");
  if (is_stopped_) return;
  reply_bytes_ -= in_flight_reply_bytes_;
  const auto now = std::chrono::steady_clock::now();
  for (const auto queued_at : in_flight_frames_) context_.latencies.write.observe(now - queued_at);
  frames_sent_.fetch_add(in_flight_frames_.size(), std::memory_order_relaxed);
  do_write();
}

void Session::fail(error_code ec, const char* what) {
  if (ec == asio::error::operation_aborted) return;
  if (ec == asio::error::eof || ec == asio::error::connection_reset) {
    spdlog::info("{} {}: closed by peer", kind(), peer_);
  } else {
    spdlog::warn("{} {}: {}: {}", kind(), peer_, what, ec.message());
  }
  close();
}

void Session::close() {
  if (is_stopped_) return;
  is_stopped_ = true;
  context_.control.session_closed(*this);
  control_.clear();
  frames_.clear();
  requests_.clear();
  pending_request_bytes_ = 0;
  close_transport();  // frees a partial message's bytes at once
  account_buffered();
  queued_.store(0, std::memory_order_relaxed);
  timer_.cancel();
}

}  // namespace facerelay::server
