#include "server/session.h"

#include <algorithm>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/buffer.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/write.hpp>

#include "server/control.h"
#include "server/ingest.h"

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

Session::Session(tcp::socket socket, SessionContext context)
    : socket_(std::move(socket)), context_(context), read_buffer_(64 * 1024) {
  context_.queue_depth = std::max<std::size_t>(context_.queue_depth, 1);
}

void Session::start() {
  asio::post(socket_.get_executor(), [self = shared_from_this()] {
    error_code ec;
    const tcp::endpoint peer = self->socket_.remote_endpoint(ec);
    self->peer_ = ec ? std::string("unknown peer")
                     : peer.address().to_string() + ":" + std::to_string(peer.port());
    {
      std::lock_guard lock(self->name_mutex_);
      self->peer_label_ = self->peer_;
    }
    self->socket_.set_option(tcp::no_delay(true), ec);
    if (ec) spdlog::warn("session {}: TCP_NODELAY: {}", self->peer_, ec.message());
    spdlog::info("session {}: connected", self->peer_);
    self->do_read();
  });
}

void Session::stop() {
  asio::post(socket_.get_executor(), [self = shared_from_this()] { self->close(); });
}

void Session::deliver(std::shared_ptr<const std::string> frame) {
  const auto queued_at = std::chrono::steady_clock::now();
  asio::post(socket_.get_executor(),
             [self = shared_from_this(), frame = std::move(frame), queued_at] {
               if (self->is_stopped_) return;
               if (self->frames_.size() >= self->context_.queue_depth) {
                 self->frames_.pop_front();
                 self->frames_dropped_.fetch_add(1, std::memory_order_relaxed);
                 self->context_.subscriber_queue_drops.fetch_add(1, std::memory_order_relaxed);
               }
               self->frames_.push_back({std::move(frame), queued_at});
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
  decoder_.append(std::string_view(read_buffer_.data(), n));
  for (;;) {
    const wire::DecodeResult result = decoder_.next();
    if (result.status == wire::DecodeStatus::kNeedMoreData) break;
    if (result.status == wire::DecodeStatus::kFailed) {
      context_.bad_input.report(
          BadInput::kMalformedEnvelope,
          "session " + peer_ + ": broken stream, closing: " + decoder_.error());
      return close();
    }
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
  do_read();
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
  has_hello_ = true;
  v1::Envelope welcome;
  welcome.mutable_welcome()->set_protocol_version(wire::kProtocolVersion);
  welcome.mutable_welcome()->set_server_name(std::string(kServerName));
  welcome.mutable_welcome()->set_max_message_size(
      static_cast<std::uint32_t>(wire::kDefaultMaxMessageSize));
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
  if (requests_.size() >= kMaxPendingRequests) {
    v1::Reply reply;
    reply.set_request_id(request.request_id());
    reply.set_status(v1::STATUS_CODE_RESOURCE_EXHAUSTED);
    reply.set_message("request " + std::to_string(request.request_id()) + ": " +
                      std::to_string(kMaxPendingRequests) +
                      " requests of this connection already wait for their reply");
    return send_reply(std::move(reply));
  }
  requests_.push_back(request);
  if (!is_request_running_) run_next_request();
}

void Session::run_next_request() {
  if (requests_.empty() || is_stopped_) {
    is_request_running_ = false;
    return;
  }
  is_request_running_ = true;
  const v1::Request request = std::move(requests_.front());
  requests_.pop_front();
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
  control_.push_back(std::move(bytes));
  if (!is_writing_) do_write();
}

// Replies first: they are never dropped and never wait behind a backlog of frames.
void Session::do_write() {
  in_flight_.clear();
  in_flight_frames_.clear();
  while (!control_.empty() && in_flight_.size() < kMaxGatheredWrites) {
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
  queued_.store(0, std::memory_order_relaxed);
  error_code ignored;
  socket_.shutdown(tcp::socket::shutdown_both, ignored);
  socket_.close(ignored);
}

}  // namespace facerelay::server
