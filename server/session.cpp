#include "server/session.h"

#include <algorithm>
#include <optional>
#include <string_view>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/buffer.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/write.hpp>

#include "server/control.h"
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

// Bytes of a partial message kept to check it against the limits: its length prefix
// and the first bytes an upload is recognised by.
constexpr std::size_t kHeadSize = wire::kMaxVarint32Size + kUploadPrefixSize;

// Compares without an early exit, so the time taken does not tell how much matched.
bool same_token(std::string_view given, std::string_view token) {
  unsigned char difference = given.size() == token.size() ? 0 : 1;
  for (std::size_t i = 0; i < given.size(); ++i) {
    difference |= static_cast<unsigned char>(given[i] ^ token[i % token.size()]);
  }
  return difference == 0;
}

// The length prefix of `head`, or nullopt while it is incomplete.
std::optional<std::pair<std::uint64_t, std::size_t>> length_prefix(std::string_view head) {
  std::uint64_t length = 0;
  for (std::size_t i = 0; i < head.size() && i < wire::kMaxVarint32Size; ++i) {
    const auto byte = static_cast<unsigned char>(head[i]);
    length |= static_cast<std::uint64_t>(byte & 0x7fu) << (7 * i);
    if ((byte & 0x80u) == 0) return std::make_pair(length, i + 1);
  }
  return std::nullopt;  // incomplete, or too long: the decoder fails the latter
}

}  // namespace

Session::Session(tcp::socket socket, SessionContext context)
    : socket_(std::move(socket)),
      context_(context),
      read_buffer_(64 * 1024),
      decoder_(wire::DelimitedDecoderOptions{
          std::max(context.limits.max_message_size, context.limits.max_upload_size)}),
      timer_(socket_.get_executor()) {
  context_.queue_depth = std::max<std::size_t>(context_.queue_depth, 1);
  connected_at_ = last_read_at_ = std::chrono::steady_clock::now();
}

void Session::start() {
  asio::post(socket_.get_executor(), [self = shared_from_this()] {
    error_code ec;
    const tcp::endpoint peer = self->socket_.remote_endpoint(ec);
    self->peer_ = ec ? std::string("unknown peer")
                     : peer.address().to_string() + ":" + std::to_string(peer.port());
    self->is_loopback_peer_ =
        !ec &&
        (peer.address().is_loopback() ||
         (peer.address().is_v6() && peer.address().to_v6().is_v4_mapped() &&
          boost::asio::ip::make_address_v4(boost::asio::ip::v4_mapped, peer.address().to_v6())
              .is_loopback()));
    {
      std::lock_guard lock(self->name_mutex_);
      self->peer_label_ = self->peer_;
    }
    self->socket_.set_option(tcp::no_delay(true), ec);
    if (ec) spdlog::warn("session {}: TCP_NODELAY: {}", self->peer_, ec.message());
    spdlog::info("session {}: connected", self->peer_);
    self->do_read();
    self->do_tick();
  });
}

void Session::stop() {
  asio::post(socket_.get_executor(), [self = shared_from_this()] { self->close(); });
}

void Session::deliver(std::uint32_t rig_id, std::shared_ptr<const std::string> frame) {
  const auto queued_at = std::chrono::steady_clock::now();
  asio::post(socket_.get_executor(), [self = shared_from_this(), rig_id, frame = std::move(frame),
                                      queued_at] {
    if (self->is_stopped_) return;
    // Each rig's frames have `queue_depth` places: a subscriber of many rigs
    // loses nothing when each rig's frame arrives in the same instant, and a
    // slow one drops the oldest frame of the rig that overflowed.
    const auto of_rig = [rig_id](const QueuedFrame& f) { return f.rig_id == rig_id; };
    if (static_cast<std::size_t>(std::count_if(self->frames_.begin(), self->frames_.end(),
                                               of_rig)) >= self->context_.queue_depth) {
      self->frames_.erase(std::find_if(self->frames_.begin(), self->frames_.end(), of_rig));
      self->frames_dropped_.fetch_add(1, std::memory_order_relaxed);
      self->context_.subscriber_queue_drops.fetch_add(1, std::memory_order_relaxed);
    }
    self->frames_.push_back({rig_id, std::move(frame), queued_at});
    self->queued_.store(self->frames_.size(), std::memory_order_relaxed);
    if (!self->is_writing_) self->do_write();
  });
}

void Session::send_reply(v1::Reply reply) {
  v1::Envelope envelope;
  *envelope.mutable_reply() = std::move(reply);
  asio::post(socket_.get_executor(), [self = shared_from_this(), bytes = serialized(envelope)] {
    self->queue_control(bytes);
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
  stats.set_queue_depth(static_cast<std::uint32_t>(context_.queue_depth));
  return stats;
}

std::string Session::metric_labels() const {
  std::lock_guard lock(name_mutex_);
  return MetricsText::label("subscriber", peer_label_) + "," +
         MetricsText::label("client", client_name_);
}

void Session::do_read() {
  socket_.async_read_some(
      asio::buffer(read_buffer_),
      [self = shared_from_this()](error_code ec, std::size_t n) { self->on_read(ec, n); });
}

void Session::on_read(error_code ec, std::size_t n) {
  if (ec) return fail(ec, "read");
  if (is_stopped_ || is_closing_after_write_) return;
  const std::string_view chunk(read_buffer_.data(), n);
  const std::uint64_t chunk_start = stream_in_;
  stream_in_ += n;
  last_read_at_ = std::chrono::steady_clock::now();
  decoder_.append(chunk);
  for (;;) {
    const std::size_t before = decoder_.buffered_size();
    const wire::DecodeResult result = decoder_.next();
    if (result.status == wire::DecodeStatus::kNeedMoreData) break;
    if (result.status == wire::DecodeStatus::kFailed) {
      const bool is_too_large = decoder_.error().find("exceeds") != std::string::npos;
      context_.bad_input.report(
          is_too_large ? BadInput::kMessageTooLarge : BadInput::kMalformedEnvelope,
          "session " + peer_ + ": broken stream, closing: " + decoder_.error());
      return close();
    }
    stream_out_ += before - decoder_.buffered_size();
    if (!is_head_allowed_ && !allows_message(result.message.size(), result.message, true)) return;
    is_head_allowed_ = false;
    v1::Envelope envelope;
    if (!envelope.ParseFromArray(result.message.data(), static_cast<int>(result.message.size()))) {
      context_.bad_input.report(BadInput::kMalformedEnvelope,
                                "session " + peer_ + ": a " +
                                    std::to_string(result.message.size()) +
                                    "-byte message is not an Envelope");
      continue;
    }
    handle(envelope);
    if (is_stopped_ || is_closing_after_write_) return;
  }
  if (decoder_.buffered_size() == 0) {
    head_start_ = stream_out_;
    head_.clear();
  } else {
    remember_head(chunk, chunk_start);
    if (!is_head_allowed_) {
      if (const auto prefix = length_prefix(head_)) {
        if (!allows_message(prefix->first, std::string_view(head_).substr(prefix->second), false)) {
          return;
        }
      }
    }
  }
  account_buffered();
  if (is_stopped_) return;
  do_read();
}

void Session::remember_head(std::string_view chunk, std::uint64_t chunk_start) {
  if (head_start_ != stream_out_) {  // a new partial message began in this chunk
    head_start_ = stream_out_;
    head_.assign(chunk.substr(static_cast<std::size_t>(stream_out_ - chunk_start), kHeadSize));
    is_head_allowed_ = false;
    message_started_at_ = last_read_at_;
  } else if (head_.empty()) {  // it begins at this chunk
    head_.assign(chunk.substr(0, kHeadSize));
    message_started_at_ = last_read_at_;
  } else if (head_.size() < kHeadSize) {
    head_.append(chunk.substr(0, kHeadSize - head_.size()));
  }
}

bool Session::allows_message(std::uint64_t length, std::string_view head, bool is_whole) {
  if (length <= context_.limits.max_message_size) {
    is_head_allowed_ = !is_whole;
    return true;
  }
  const std::string what = "session " + peer_ + ": a message of " + std::to_string(length) +
                           " bytes, over max_message_size " +
                           std::to_string(context_.limits.max_message_size);
  if (!may_control_) {
    refuse(BadInput::kMessageTooLarge, what + " (only uploads by a controller may be), closing");
    return false;
  }
  if (length > context_.limits.max_upload_size) {
    refuse(BadInput::kMessageTooLarge, what + " and max_upload_size " +
                                           std::to_string(context_.limits.max_upload_size) +
                                           ", closing");
    return false;
  }
  switch (upload_prefix(head)) {
    case UploadPrefix::kUpload:
      is_head_allowed_ = !is_whole;
      return true;
    case UploadPrefix::kNeedMore:
      if (!is_whole && head.size() < kUploadPrefixSize) return true;  // decided on more bytes
      [[fallthrough]];
    case UploadPrefix::kNotUpload:
      break;
  }
  refuse(BadInput::kMessageTooLarge, what + ", and it is no register_rig upload, closing");
  return false;
}

void Session::account_buffered() {
  const std::size_t mine = decoder_.buffered_size() + pending_request_bytes_;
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
           "session " + peer_ + ": " + std::to_string(total) +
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
    if (!self->has_hello_ && now - self->connected_at_ >= limits.handshake_timeout) {
      return self->refuse(BadInput::kHandshakeTimeout,
                          "session " + self->peer_ + ": no Hello within " +
                              ms(limits.handshake_timeout) + " ms, closing");
    }
    if (self->decoder_.buffered_size() > 0 &&
        now - self->message_started_at_ >= limits.message_timeout) {
      return self->refuse(BadInput::kMessageTimeout,
                          "session " + self->peer_ + ": a message begun " +
                              ms(now - self->message_started_at_) + " ms ago is still " +
                              "incomplete (" + std::to_string(self->decoder_.buffered_size()) +
                              " bytes), closing");
    }
    const bool is_busy = self->is_request_running_ || self->is_subscriber();
    if (!is_busy) {
      if (now - self->last_read_at_ >= limits.idle_timeout) {
        return self->refuse(BadInput::kIdleTimeout, "session " + self->peer_ + ": nothing for " +
                                                        ms(now - self->last_read_at_) +
                                                        " ms, closing");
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
    default:
      return context_.bad_input.report(BadInput::kMalformedEnvelope,
                                       "session " + peer_ + ": unexpected envelope content " +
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
    context_.bad_input.report(BadInput::kUnsupportedProtocol, "session " + peer_ + ": " + message);
    v1::Envelope refusal;
    refusal.mutable_reply()->set_request_id(0);
    refusal.mutable_reply()->set_status(v1::STATUS_CODE_UNIMPLEMENTED);
    refusal.mutable_reply()->set_message(message);
    is_closing_after_write_ = true;
    queue_control(serialized(refusal));
    return;
  }
  const std::string& token = context_.limits.control_token;
  if (!token.empty() && !hello.control_token().empty() &&
      !same_token(hello.control_token(), token)) {
    const std::string message = "hello: the control token of the client '" + hello.client_name() +
                                "' is wrong; closing the connection";
    context_.bad_input.report(BadInput::kUnauthorized, "session " + peer_ + ": " + message);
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
  may_control_ = token.empty() ? is_loopback_peer_ : same_token(hello.control_token(), token);
  v1::Envelope welcome;
  welcome.mutable_welcome()->set_protocol_version(wire::kProtocolVersion);
  welcome.mutable_welcome()->set_server_name(std::string(kServerName));
  welcome.mutable_welcome()->set_max_message_size(static_cast<std::uint32_t>(
      may_control_ ? std::max(context_.limits.max_upload_size, context_.limits.max_message_size)
                   : context_.limits.max_message_size));
  queue_control(serialized(welcome));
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
    context_.bad_input.report(BadInput::kUnauthorized, "session " + peer_ + ": " + reply.message());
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
        *envelope.mutable_reply() = std::move(reply);
        asio::post(self->socket_.get_executor(), [self, bytes = serialized(envelope)] {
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
                  "session " + peer_ + ": " + std::to_string(reply_bytes_) +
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
  while (!frames_.empty() && in_flight_.size() < kMaxGatheredWrites) {
    in_flight_.push_back(std::move(frames_.front().bytes));
    in_flight_frames_.push_back(frames_.front().queued_at);
    frames_.pop_front();
  }
  queued_.store(frames_.size(), std::memory_order_relaxed);
  if (in_flight_.empty()) {
    is_writing_ = false;
    if (is_closing_after_write_) close();
    return;
  }
  is_writing_ = true;
  std::vector<asio::const_buffer> buffers;
  buffers.reserve(in_flight_.size());
  for (const auto& bytes : in_flight_) buffers.push_back(asio::buffer(*bytes));
  asio::async_write(socket_, buffers, [self = shared_from_this()](error_code ec, std::size_t) {
    if (ec) return self->fail(ec, "write");
    self->reply_bytes_ -= self->in_flight_reply_bytes_;
    const auto now = std::chrono::steady_clock::now();
    for (const auto queued_at : self->in_flight_frames_) {
      self->context_.latencies.write.observe(now - queued_at);
    }
    self->frames_sent_.fetch_add(self->in_flight_frames_.size(), std::memory_order_relaxed);
    self->do_write();
  });
}

void Session::fail(error_code ec, const char* what) {
  if (ec == asio::error::operation_aborted) return;
  if (ec == asio::error::eof || ec == asio::error::connection_reset) {
    spdlog::info("session {}: closed by peer", peer_);
  } else {
    spdlog::warn("session {}: {}: {}", peer_, what, ec.message());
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
  decoder_ = wire::DelimitedDecoder();  // frees a partial message's bytes at once
  head_ = std::string();
  account_buffered();
  queued_.store(0, std::memory_order_relaxed);
  timer_.cancel();
  error_code ignored;
  socket_.shutdown(tcp::socket::shutdown_both, ignored);
  socket_.close(ignored);
}

}  // namespace facerelay::server
