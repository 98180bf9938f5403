#include "server/daemon.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <deque>
#include <exception>
#include <filesystem>
#include <functional>
#include <system_error>
#include <thread>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/write.hpp>

#include "proto/wire/framing.h"
#include "proto/wire/marker_packing.h"
#include "proto/wire/vertex_encoding.h"

namespace facerelay::server {

namespace asio = boost::asio;
using boost::asio::ip::tcp;
using boost::asio::ip::udp;
using boost::system::error_code;

namespace {

constexpr std::string_view kServerName = "facerelayd";
// Apply times remembered per rig for the p50 / p99 of `RigStats`.
constexpr std::size_t kApplyTimeHistory = 256;

std::chrono::nanoseconds steady_now() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::steady_clock::now().time_since_epoch());
}

std::uint64_t realtime_ns() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
}

std::span<std::byte> as_writable_bytes(std::string& s) {
  return {reinterpret_cast<std::byte*>(s.data()), s.size()};
}

void set_status(v1::Reply& reply, v1::StatusCode status, std::string message) {
  reply.set_status(status);
  reply.set_message(std::move(message));
}

std::shared_ptr<const std::string> serialized(const v1::Envelope& envelope) {
  auto bytes = std::make_shared<std::string>();
  wire::append_delimited(envelope, *bytes);
  return bytes;
}

}  // namespace

std::string_view bad_input_name(BadInput reason) {
  switch (reason) {
    case BadInput::kMalformedDatagram:
      return "malformed_datagram";
    case BadInput::kMalformedEnvelope:
      return "malformed_envelope";
    case BadInput::kUndescribedSource:
      return "undescribed_source";
    case BadInput::kUnknownRevision:
      return "unknown_revision";
    case BadInput::kWrongMarkerCount:
      return "wrong_marker_count";
    case BadInput::kMalformedMarkers:
      return "malformed_markers";
    case BadInput::kNanPositions:
      return "nan_positions";
    case BadInput::kStaleFrame:
      return "stale_frame";
    case BadInput::kApplyFailed:
      return "apply_failed";
    case BadInput::kCount:
      break;
  }
  return "unknown";
}

// ---------------------------------------------------------------------------------------
// State shared between ingest and the rigs

// A source's description as the rigs need it; immutable once published.
struct Server::Description {
  std::uint32_t source_id = 0;
  std::uint32_t revision = 0;
  std::vector<std::string> marker_names;
};

// One checked frame in the source's marker order; immutable once published.
struct Server::MarkerSample {
  std::shared_ptr<const Description> description;
  std::uint64_t sequence = 0;
  std::uint64_t capture_time_ns = 0;
  v1::Timecode timecode;
  std::vector<float> positions;        // #M by 3
  std::vector<std::uint8_t> validity;  // #M
  std::chrono::steady_clock::time_point ingest_time;
};

// Per-source ingest state, under the ingest lock.
struct Server::Source {
  std::shared_ptr<const Description> description;
  wire::SequenceTracker tracker;
  std::shared_ptr<const MarkerSample> newest;
  std::uint64_t frames_received = 0;
  std::uint64_t markers_invalid = 0;
};

struct Subscription {
  std::weak_ptr<void> session_lifetime;  // expires with the session
  const void* session = nullptr;         // identity, for unsubscribe
  std::function<void(std::shared_ptr<const std::string>)> deliver;
  v1::VertexEncoding encoding = v1::VERTEX_ENCODING_FLOAT32;
  std::uint32_t decimation = 1;
};

struct Server::Rig {
  Rig(asio::io_context& io, std::uint32_t id_, std::string name_,
      std::unique_ptr<RemapStage> stage_)
      : id(id_), name(std::move(name_)), stage(std::move(stage_)), strand(asio::make_strand(io)) {
    markers.resize(3 * stage->marker_names().size());
    validity.resize(stage->marker_names().size());
    vertices.resize(3 * stage->vertex_count());
  }

  const std::uint32_t id;
  const std::string name;
  const std::unique_ptr<RemapStage> stage;
  asio::strand<asio::io_context::executor_type> strand;

  std::atomic<std::uint32_t> source_id{0};
  std::atomic<bool> is_calibrated{false};
  std::atomic<std::uint64_t> frames_applied{0};

  // Only on `strand`.
  std::uint64_t sequence = 0;
  std::vector<float> markers;
  std::vector<std::uint8_t> validity;
  std::vector<float> vertices;
  std::shared_ptr<const Description> mapped_description;
  std::vector<std::ptrdiff_t> mapping;  // rig marker -> source marker, -1 when absent
  v1::Envelope envelope;
  std::vector<Subscription> snapshot;

  std::mutex subscribers_mutex;
  std::vector<Subscription> subscribers;

  std::mutex apply_times_mutex;
  std::vector<std::uint64_t> apply_times_ns;
  std::size_t apply_times_next = 0;

  // What the state directory holds of the rig; saved under the lock, so in order.
  std::mutex record_mutex;
  state::v1::RigRecord record;
  bool is_removed = false;  // unregistered: saved no more
};

// Collects the rigs' answers to one calibrate_actor request; the last rig replies.
struct Server::CalibrationJoin {
  std::shared_ptr<Session> session;
  v1::Reply reply;
  std::atomic<std::size_t> remaining{0};
  std::mutex errors_mutex;
  std::string errors;
};

// ---------------------------------------------------------------------------------------
// Session: one TCP connection (controller, TCP source and/or subscriber)

class Server::Session : public std::enable_shared_from_this<Session> {
 public:
  Session(Server& server, tcp::socket socket)
      : server_(server),
        socket_(std::move(socket)),
        read_buffer_(64 * 1024),
        queue_depth_(server.options_.subscriber_queue_depth) {}

  void start() {
    asio::post(socket_.get_executor(), [self = shared_from_this()] {
      error_code ec;
      const tcp::endpoint peer = self->socket_.remote_endpoint(ec);
      self->peer_ = ec ? std::string("unknown peer")
                       : peer.address().to_string() + ":" + std::to_string(peer.port());
      {
        std::lock_guard lock(self->name_mutex_);
        self->peer_label_ = self->peer_;
      }
      spdlog::info("session {}: connected", self->peer_);
      self->do_read();
    });
  }

  // Thread-safe; idempotent.
  void stop() {
    asio::post(socket_.get_executor(), [self = shared_from_this()] { self->close(); });
  }

  // Thread-safe: queues a serialized frame envelope, dropping the oldest when full.
  void deliver(std::shared_ptr<const std::string> frame) {
    const auto queued_at = std::chrono::steady_clock::now();
    asio::post(socket_.get_executor(),
               [self = shared_from_this(), frame = std::move(frame), queued_at] {
                 if (self->is_stopped_) return;
                 if (self->frames_.size() >= self->queue_depth_) {
                   self->frames_.pop_front();
                   self->frames_dropped_.fetch_add(1, std::memory_order_relaxed);
                   self->server_.subscriber_queue_drops_.fetch_add(1, std::memory_order_relaxed);
                 }
                 self->frames_.push_back({std::move(frame), queued_at});
                 self->queued_.store(self->frames_.size(), std::memory_order_relaxed);
                 if (!self->is_writing_) self->do_write();
               });
  }

  // Thread-safe: sends a reply (never dropped).
  void send_reply(v1::Reply reply) {
    v1::Envelope envelope;
    *envelope.mutable_reply() = std::move(reply);
    asio::post(socket_.get_executor(), [self = shared_from_this(), bytes = serialized(envelope)] {
      self->queue_control(bytes);
    });
  }

  bool is_subscriber() const { return is_subscriber_.load(); }

  v1::SubscriberStats stats() const {
    v1::SubscriberStats stats;
    {
      std::lock_guard lock(name_mutex_);
      stats.set_client_name(client_name_);
    }
    stats.set_frames_sent(frames_sent_.load(std::memory_order_relaxed));
    stats.set_frames_dropped(frames_dropped_.load(std::memory_order_relaxed));
    stats.set_queue_depth(static_cast<std::uint32_t>(queue_depth_));
    return stats;
  }

  // The labels of this subscriber's metrics, `subscriber="...",client="..."`.
  std::string metric_labels() const {
    std::lock_guard lock(name_mutex_);
    return MetricsText::label("subscriber", peer_label_) + "," +
           MetricsText::label("client", client_name_);
  }

  // Frames waiting in the queue now.
  std::size_t queued() const { return queued_.load(std::memory_order_relaxed); }

 private:
  void do_read() {
    socket_.async_read_some(
        asio::buffer(read_buffer_),
        [self = shared_from_this()](error_code ec, std::size_t n) { self->on_read(ec, n); });
  }

  void on_read(error_code ec, std::size_t n) {
    if (ec) return fail(ec, "read");
    decoder_.append(std::string_view(read_buffer_.data(), n));
    for (;;) {
      const wire::DecodeResult result = decoder_.next();
      if (result.status == wire::DecodeStatus::kNeedMoreData) break;
      if (result.status == wire::DecodeStatus::kFailed) {
        server_.report(BadInput::kMalformedEnvelope,
                       "session " + peer_ + ": broken stream, closing: " + decoder_.error());
        return close();
      }
      v1::Envelope envelope;
      if (!envelope.ParseFromArray(result.message.data(),
                                   static_cast<int>(result.message.size()))) {
        server_.report(BadInput::kMalformedEnvelope, "session " + peer_ + ": a " +
                                                         std::to_string(result.message.size()) +
                                                         "-byte message is not an Envelope");
        continue;
      }
      handle(envelope);
      if (is_stopped_) return;
    }
    do_read();
  }

  void handle(const v1::Envelope& envelope) {
    switch (envelope.content_case()) {
      case v1::Envelope::kHello: {
        {
          std::lock_guard lock(name_mutex_);
          client_name_ = envelope.hello().client_name();
        }
        has_hello_ = true;
        if (envelope.hello().protocol_version() != wire::kProtocolVersion) {
          spdlog::warn("session {}: client speaks protocol {}, this daemon {}", peer_,
                       envelope.hello().protocol_version(), wire::kProtocolVersion);
        }
        v1::Envelope welcome;
        welcome.mutable_welcome()->set_protocol_version(wire::kProtocolVersion);
        welcome.mutable_welcome()->set_server_name(std::string(kServerName));
        welcome.mutable_welcome()->set_max_message_size(
            static_cast<std::uint32_t>(wire::kDefaultMaxMessageSize));
        queue_control(serialized(welcome));
        return;
      }
      case v1::Envelope::kRequest:
        return handle_request(envelope.request());
      case v1::Envelope::kStreamDescription:
        return server_.ingest_description(envelope.stream_description());
      case v1::Envelope::kMarkerFrame:
        return server_.ingest_frame(envelope.marker_frame());
      default:
        server_.report(BadInput::kMalformedEnvelope, "session " + peer_ +
                                                         ": unexpected envelope content " +
                                                         std::to_string(envelope.content_case()));
        return;
    }
  }

  void handle_request(const v1::Request& request) {
    v1::Reply reply;
    reply.set_request_id(request.request_id());
    if (!has_hello_) {
      set_status(reply, v1::STATUS_CODE_FAILED_PRECONDITION,
                 "request " + std::to_string(request.request_id()) + ": send Hello first");
      return send_reply(std::move(reply));
    }
    switch (request.command_case()) {
      case v1::Request::kRegisterRig:
        server_.register_rig(request.register_rig(), reply);
        break;
      case v1::Request::kUnregisterRig:
        server_.unregister_rig(request.unregister_rig(), reply);
        break;
      case v1::Request::kListRigs:
        server_.list_rigs(reply);
        break;
      case v1::Request::kBindSource:
        server_.bind_source(request.bind_source(), reply);
        break;
      case v1::Request::kSubscribe: {
        server_.subscribe(shared_from_this(), request.subscribe(), reply);
        if (reply.status() == v1::STATUS_CODE_OK) {
          is_subscriber_ = true;
          for (std::uint32_t id : request.subscribe().rig_ids()) subscribed_.push_back(id);
        }
        break;
      }
      case v1::Request::kUnsubscribe: {
        std::vector<std::uint32_t> ids(request.unsubscribe().rig_ids().begin(),
                                       request.unsubscribe().rig_ids().end());
        if (ids.empty()) ids = subscribed_;
        server_.unsubscribe(*this, ids);
        std::erase_if(subscribed_, [&](std::uint32_t id) {
          return std::find(ids.begin(), ids.end(), id) != ids.end();
        });
        set_status(reply, v1::STATUS_CODE_OK,
                   "unsubscribe: " + std::to_string(ids.size()) + " rig(s)");
        break;
      }
      case v1::Request::kCalibrateActor:
        if (server_.calibrate_actor(shared_from_this(), request.calibrate_actor(), reply)) return;
        break;
      case v1::Request::kGetStats:
        *reply.mutable_get_stats() = server_.stats();
        set_status(reply, v1::STATUS_CODE_OK, "get_stats");
        break;
      default:
        set_status(reply, v1::STATUS_CODE_UNIMPLEMENTED,
                   "request " + std::to_string(request.request_id()) + ": unknown command " +
                       std::to_string(request.command_case()));
        break;
    }
    send_reply(std::move(reply));
  }

  void queue_control(std::shared_ptr<const std::string> bytes) {
    if (is_stopped_) return;
    control_.push_back(std::move(bytes));
    if (!is_writing_) do_write();
  }

  // Replies first: they are never dropped and never wait behind a backlog of frames.
  void do_write() {
    std::shared_ptr<const std::string> next;
    bool is_frame = false;
    std::chrono::steady_clock::time_point queued_at;
    if (!control_.empty()) {
      next = std::move(control_.front());
      control_.pop_front();
    } else if (!frames_.empty()) {
      next = std::move(frames_.front().bytes);
      queued_at = frames_.front().queued_at;
      frames_.pop_front();
      queued_.store(frames_.size(), std::memory_order_relaxed);
      is_frame = true;
    } else {
      is_writing_ = false;
      return;
    }
    is_writing_ = true;
    const asio::const_buffer buffer = asio::buffer(*next);
    asio::async_write(
        socket_, buffer,
        [self = shared_from_this(), next = std::move(next), is_frame, queued_at](error_code ec,
                                                                                 std::size_t) {
          if (ec) return self->fail(ec, "write");
          if (is_frame) {
            self->frames_sent_.fetch_add(1, std::memory_order_relaxed);
            self->server_.write_latency_.observe(std::chrono::steady_clock::now() - queued_at);
          }
          self->do_write();
        });
  }

  void fail(error_code ec, const char* what) {
    if (ec == asio::error::operation_aborted) return;
    if (ec == asio::error::eof || ec == asio::error::connection_reset) {
      spdlog::info("session {}: closed by peer", peer_);
    } else {
      spdlog::warn("session {}: {}: {}", peer_, what, ec.message());
    }
    close();
  }

  void close() {
    if (is_stopped_) return;
    is_stopped_ = true;
    server_.unsubscribe(*this, subscribed_);
    subscribed_.clear();
    control_.clear();
    frames_.clear();
    queued_.store(0, std::memory_order_relaxed);
    error_code ignored;
    socket_.shutdown(tcp::socket::shutdown_both, ignored);
    socket_.close(ignored);
  }

  Server& server_;
  tcp::socket socket_;  // its executor is this session's strand
  std::string peer_;
  std::vector<char> read_buffer_;
  wire::DelimitedDecoder decoder_;
  std::deque<std::shared_ptr<const std::string>> control_;
  struct QueuedFrame {
    std::shared_ptr<const std::string> bytes;
    std::chrono::steady_clock::time_point queued_at;
  };
  std::deque<QueuedFrame> frames_;
  const std::size_t queue_depth_;
  bool is_writing_ = false;
  bool is_stopped_ = false;
  bool has_hello_ = false;
  std::vector<std::uint32_t> subscribed_;

  std::atomic<bool> is_subscriber_{false};
  std::atomic<std::uint64_t> frames_sent_{0};
  std::atomic<std::uint64_t> frames_dropped_{0};
  std::atomic<std::size_t> queued_{0};
  mutable std::mutex name_mutex_;
  std::string client_name_;
  std::string peer_label_;
};

// ---------------------------------------------------------------------------------------
// Server: setup, accept, receive, stop

Server::Server(ServerOptions options, RemapStageFactory factory)
    : options_(std::move(options)),
      factory_(std::move(factory)),
      start_time_(std::chrono::steady_clock::now()),
      io_(static_cast<int>(std::max<std::size_t>(options_.worker_threads, 1))),
      strand_(asio::make_strand(io_)),
      signals_(io_, SIGINT, SIGTERM),
      acceptor_(strand_),
      udp_socket_(strand_),
      udp_buffer_(64 * 1024) {
  options_.worker_threads = std::max<std::size_t>(options_.worker_threads, 1);
  options_.subscriber_queue_depth = std::max<std::size_t>(options_.subscriber_queue_depth, 1);
  const asio::ip::address address = asio::ip::make_address(options_.bind_address);

  const tcp::endpoint tcp_endpoint(address, options_.tcp_port);
  acceptor_.open(tcp_endpoint.protocol());
  acceptor_.set_option(tcp::acceptor::reuse_address(true));
  acceptor_.bind(tcp_endpoint);
  acceptor_.listen();
  tcp_port_ = acceptor_.local_endpoint().port();

  const udp::endpoint udp_endpoint(address, options_.udp_port);
  udp_socket_.open(udp_endpoint.protocol());
  udp_socket_.bind(udp_endpoint);
  udp_port_ = udp_socket_.local_endpoint().port();

  metrics_ = std::make_unique<MetricsEndpoint>(io_, tcp::endpoint(address, options_.metrics_port),
                                               [this] { return metrics_text(); });
  metrics_port_ = metrics_->port();

  for (std::size_t i = 0; i < static_cast<std::size_t>(BadInput::kCount); ++i) {
    log_limiters_.emplace_back(5, std::chrono::seconds(1));
  }
  if (!options_.state_directory.empty()) {
    store_.emplace(options_.state_directory);
    restore_registry();
  }
  spdlog::info("{}: TCP {}:{}, UDP {}:{}, metrics http://{}:{}/metrics, {} worker thread(s)",
               kServerName, options_.bind_address, tcp_port_, options_.bind_address, udp_port_,
               options_.bind_address, metrics_port_, options_.worker_threads);
}

Server::~Server() = default;

void Server::run(std::function<void()> on_serving) {
  asio::post(strand_, [this, on_serving = std::move(on_serving)] {
    if (is_stopping_) return;  // stop() came first: start nothing
    do_await_signal();
    do_accept();
    do_receive();
    metrics_->start();
    if (on_serving) on_serving();
  });
  std::vector<std::thread> threads;
  for (std::size_t i = 1; i < options_.worker_threads; ++i) {
    threads.emplace_back([this] { io_.run(); });
  }
  io_.run();
  for (std::thread& thread : threads) thread.join();
  spdlog::info("{}: stopped", kServerName);
}

void Server::stop() {
  asio::post(strand_, [this] {
    if (is_stopping_) return;
    is_stopping_ = true;
    spdlog::info("{}: stopping", kServerName);
    error_code ignored;
    acceptor_.close(ignored);
    udp_socket_.close(ignored);
    signals_.cancel(ignored);
    metrics_->stop();
    std::vector<std::shared_ptr<Session>> sessions;
    {
      std::lock_guard lock(sessions_mutex_);
      for (const auto& weak : sessions_) {
        if (auto session = weak.lock()) sessions.push_back(std::move(session));
      }
      sessions_.clear();
    }
    for (const auto& session : sessions) session->stop();
  });
}

void Server::do_await_signal() {
  signals_.async_wait(asio::bind_executor(strand_, [this](error_code ec, int signal) {
    if (ec) return;  // cancelled by stop()
    spdlog::info("{}: signal {}", kServerName, signal);
    stop();
  }));
}

void Server::do_accept() {
  acceptor_.async_accept(
      asio::make_strand(io_),
      asio::bind_executor(strand_, [this](error_code ec, tcp::socket socket) {
        if (ec == asio::error::operation_aborted || is_stopping_) return;
        if (ec) {
          spdlog::warn("{}: accept: {}", kServerName, ec.message());
        } else {
          auto session = std::make_shared<Session>(*this, std::move(socket));
          {
            std::lock_guard lock(sessions_mutex_);
            std::erase_if(sessions_, [](const std::weak_ptr<Session>& s) { return s.expired(); });
            sessions_.push_back(session);
          }
          session->start();
        }
        do_accept();
      }));
}

void Server::do_receive() {
  udp_socket_.async_receive_from(asio::buffer(udp_buffer_), udp_sender_,
                                 asio::bind_executor(strand_, [this](error_code ec, std::size_t n) {
                                   if (ec == asio::error::operation_aborted || is_stopping_) return;
                                   if (ec) {
                                     spdlog::warn("{}: UDP receive: {}", kServerName, ec.message());
                                   } else {
                                     ingest_datagram(std::string_view(udp_buffer_.data(), n));
                                   }
                                   do_receive();
                                 }));
}

std::uint64_t Server::bad_input_count(BadInput reason) const {
  return bad_inputs_[static_cast<std::size_t>(reason)].load(std::memory_order_relaxed);
}

void Server::report(BadInput reason, const std::string& detail) {
  const auto index = static_cast<std::size_t>(reason);
  bad_inputs_[index].fetch_add(1, std::memory_order_relaxed);
  std::lock_guard lock(log_mutex_);
  RateLimiter& limiter = log_limiters_[index];
  if (!limiter.allow(steady_now())) return;
  const std::uint64_t suppressed = limiter.take_suppressed();
  if (suppressed == 0) {
    spdlog::warn("{}: {}", bad_input_name(reason), detail);
  } else {
    spdlog::warn("{}: {} ({} more suppressed)", bad_input_name(reason), detail, suppressed);
  }
}

// ---------------------------------------------------------------------------------------
// Ingest

void Server::ingest_datagram(std::string_view bytes) {
  v1::Datagram datagram;
  if (!datagram.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    return report(BadInput::kMalformedDatagram,
                  "a " + std::to_string(bytes.size()) + "-byte UDP datagram is not a Datagram");
  }
  if (datagram.content_case() == v1::Datagram::kFragment) {
    std::string message;
    wire::FragmentStatus status;
    {
      std::lock_guard lock(ingest_mutex_);
      status = reassembler_.add(datagram.fragment(), steady_now(), reassembled_);
      if (status == wire::FragmentStatus::kCompleted) message.swap(reassembled_);
    }
    if (status == wire::FragmentStatus::kMalformed) {
      return report(
          BadInput::kMalformedDatagram,
          "malformed fragment of source " + std::to_string(datagram.fragment().source_id()));
    }
    if (status != wire::FragmentStatus::kCompleted) return;
    if (!datagram.ParseFromString(message) || datagram.content_case() == v1::Datagram::kFragment) {
      return report(
          BadInput::kMalformedDatagram,
          "a reassembled " + std::to_string(message.size()) + "-byte message is not a Datagram");
    }
  }
  switch (datagram.content_case()) {
    case v1::Datagram::kStreamDescription:
      return ingest_description(datagram.stream_description());
    case v1::Datagram::kMarkerFrame:
      return ingest_frame(datagram.marker_frame());
    default:
      return report(BadInput::kMalformedDatagram, "an empty Datagram");
  }
}

void Server::ingest_description(const v1::StreamDescription& description) {
  auto published = std::make_shared<Description>();
  published->source_id = description.source_id();
  published->revision = description.revision();
  published->marker_names.assign(description.marker_names().begin(),
                                 description.marker_names().end());
  std::lock_guard lock(ingest_mutex_);
  Source& source = sources_[description.source_id()];
  if (source.description && source.description->revision == published->revision &&
      source.description->marker_names == published->marker_names) {
    return;  // the periodic repeat
  }
  spdlog::info("source {} '{}': revision {}, {} markers", description.source_id(),
               description.source_name(), description.revision(), description.marker_names_size());
  source.description = std::move(published);
}

std::shared_ptr<const Server::MarkerSample> Server::checked_sample(const v1::MarkerFrame& frame) {
  const std::string source_name = "source " + std::to_string(frame.source_id());
  const auto found = sources_.find(frame.source_id());
  if (found == sources_.end() || !found->second.description) {
    report(BadInput::kUndescribedSource,
           source_name + ": frame " + std::to_string(frame.sequence()) + " before any description");
    return nullptr;
  }
  Source& source = found->second;
  const Description& description = *source.description;
  if (frame.description_revision() != description.revision) {
    report(BadInput::kUnknownRevision,
           source_name + ": frame names revision " + std::to_string(frame.description_revision()) +
               ", the description is at " + std::to_string(description.revision));
    return nullptr;
  }
  const std::size_t marker_count = description.marker_names.size();
  if (frame.marker_count() != marker_count) {
    report(BadInput::kWrongMarkerCount,
           source_name + ": frame has " + std::to_string(frame.marker_count()) +
               " markers, the description " + std::to_string(marker_count));
    return nullptr;
  }
  auto sample = std::make_shared<MarkerSample>();
  sample->positions.resize(3 * marker_count);
  sample->validity.resize(marker_count);
  if (wire::unpack_markers(frame, sample->positions, sample->validity) != wire::UnpackStatus::kOk) {
    report(BadInput::kMalformedMarkers,
           source_name + ": frame " + std::to_string(frame.sequence()) + " has " +
               std::to_string(frame.positions().size()) + " position bytes and " +
               std::to_string(frame.validity().size()) + " validity bytes for " +
               std::to_string(marker_count) + " markers");
    return nullptr;
  }
  std::size_t non_finite = 0;
  for (std::size_t i = 0; i < marker_count; ++i) {
    const float* p = &sample->positions[3 * i];
    if (sample->validity[i] != 0 &&
        !(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) {
      sample->validity[i] = 0;
      ++non_finite;
    }
    if (sample->validity[i] == 0) ++source.markers_invalid;
  }
  if (non_finite > 0) {
    report(BadInput::kNanPositions, source_name + ": frame " + std::to_string(frame.sequence()) +
                                        " has " + std::to_string(non_finite) +
                                        " valid marker(s) with NaN or infinite coordinates");
  }
  sample->description = source.description;
  sample->sequence = frame.sequence();
  sample->capture_time_ns = frame.capture_time_ns();
  sample->timecode = frame.timecode();
  sample->ingest_time = std::chrono::steady_clock::now();
  return sample;
}

void Server::ingest_frame(const v1::MarkerFrame& frame) {
  std::lock_guard lock(ingest_mutex_);
  std::shared_ptr<const MarkerSample> sample = checked_sample(frame);
  if (!sample) return;
  Source& source = sources_[frame.source_id()];
  ++source.frames_received;
  if (!source.tracker.observe(frame.sequence()).is_newest()) {
    return report(BadInput::kStaleFrame, "source " + std::to_string(frame.source_id()) +
                                             ": frame " + std::to_string(frame.sequence()) +
                                             " is older than one already applied");
  }
  source.newest = sample;
  // Posting under the ingest lock keeps every rig's frames in arrival order across the
  // UDP socket and the TCP sessions; posting is not I/O.
  std::lock_guard registry_lock(registry_mutex_);
  for (const auto& [id, rig] : rigs_) {
    if (rig->source_id.load() != frame.source_id()) continue;
    asio::post(rig->strand, [this, rig = rig, sample] { process(*rig, *sample); });
  }
}

// ---------------------------------------------------------------------------------------
// Rigs: apply, encode, fan out

void Server::gather_markers(Rig& rig, const MarkerSample& sample) {
  if (rig.mapped_description != sample.description) {
    const auto rig_names = rig.stage->marker_names();
    const auto& source_names = sample.description->marker_names;
    rig.mapping.assign(rig_names.size(), -1);
    std::size_t absent = 0;
    for (std::size_t i = 0; i < rig_names.size(); ++i) {
      const auto it = std::find(source_names.begin(), source_names.end(), rig_names[i]);
      if (it != source_names.end()) {
        rig.mapping[i] = it - source_names.begin();
      } else {
        ++absent;
      }
    }
    if (absent > 0) {
      spdlog::warn("rig {} '{}': {} of its {} markers are not in source {} revision {}", rig.id,
                   rig.name, absent, rig_names.size(), sample.description->source_id,
                   sample.description->revision);
    }
    rig.mapped_description = sample.description;
  }
  for (std::size_t i = 0; i < rig.mapping.size(); ++i) {
    const std::ptrdiff_t from = rig.mapping[i];
    if (from < 0) {
      rig.validity[i] = 0;
      std::fill_n(&rig.markers[3 * i], 3, 0.0f);
      continue;
    }
    const auto s = static_cast<std::size_t>(from);
    rig.validity[i] = sample.validity[s];
    std::copy_n(&sample.positions[3 * s], 3, &rig.markers[3 * i]);
  }
}

void Server::process(Rig& rig, const MarkerSample& sample) {
  gather_markers(rig, sample);
  const auto started = std::chrono::steady_clock::now();
  queue_latency_.observe(started - sample.ingest_time);
  FrameOutput output;
  try {
    output = rig.stage->apply(rig.markers, rig.validity, rig.vertices);
  } catch (const std::exception& e) {
    return report(BadInput::kApplyFailed, "rig " + std::to_string(rig.id) + " '" + rig.name +
                                              "': frame " + std::to_string(sample.sequence) + ": " +
                                              e.what());
  }
  const auto elapsed = std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::steady_clock::now() - started);
  apply_latency_.observe(elapsed);
  {
    std::lock_guard lock(rig.apply_times_mutex);
    if (rig.apply_times_ns.size() < kApplyTimeHistory) {
      rig.apply_times_ns.push_back(static_cast<std::uint64_t>(elapsed.count()));
    } else {
      rig.apply_times_ns[rig.apply_times_next] = static_cast<std::uint64_t>(elapsed.count());
      rig.apply_times_next = (rig.apply_times_next + 1) % kApplyTimeHistory;
    }
  }
  ++rig.sequence;
  rig.frames_applied.fetch_add(1, std::memory_order_relaxed);

  {
    std::lock_guard lock(rig.subscribers_mutex);
    rig.snapshot.assign(rig.subscribers.begin(), rig.subscribers.end());
  }
  std::shared_ptr<const std::string> float32;
  std::shared_ptr<const std::string> delta_int16;
  for (const Subscription& subscription : rig.snapshot) {
    if (subscription.decimation > 1 && rig.sequence % subscription.decimation != 0) continue;
    if (subscription.session_lifetime.expired()) continue;
    std::shared_ptr<const std::string>& bytes =
        subscription.encoding == v1::VERTEX_ENCODING_DELTA_INT16 ? delta_int16 : float32;
    if (!bytes) {
      const auto encode_started = std::chrono::steady_clock::now();
      bytes = encode(rig, sample, output, subscription.encoding);
      encode_latency_.observe(std::chrono::steady_clock::now() - encode_started);
    }
    subscription.deliver(bytes);
  }
  rig.snapshot.clear();
}

std::shared_ptr<const std::string> Server::encode(Rig& rig, const MarkerSample& sample,
                                                  const FrameOutput& output,
                                                  v1::VertexEncoding encoding) {
  v1::VertexFrame& frame = *rig.envelope.mutable_vertex_frame();
  frame.set_rig_id(rig.id);
  frame.set_sequence(rig.sequence);
  frame.set_source_sequence(sample.sequence);
  frame.set_capture_time_ns(sample.capture_time_ns);
  *frame.mutable_timecode() = sample.timecode;
  v1::Quaternion& rotation = *frame.mutable_head_pose()->mutable_rotation();
  rotation.set_w(output.head_pose.rotation[0]);
  rotation.set_x(output.head_pose.rotation[1]);
  rotation.set_y(output.head_pose.rotation[2]);
  rotation.set_z(output.head_pose.rotation[3]);
  v1::Vector3& translation = *frame.mutable_head_pose()->mutable_translation();
  translation.set_x(output.head_pose.translation[0]);
  translation.set_y(output.head_pose.translation[1]);
  translation.set_z(output.head_pose.translation[2]);
  const std::size_t vertex_count = rig.stage->vertex_count();
  frame.set_vertex_count(static_cast<std::uint32_t>(vertex_count));
  std::string& payload = *frame.mutable_payload();
  bool is_encoded = false;
  if (encoding == v1::VERTEX_ENCODING_DELTA_INT16) {
    payload.resize(wire::delta_int16_payload_size(vertex_count));
    const wire::DeltaInt16Encoding result = wire::encode_delta_int16(
        rig.vertices, rig.stage->rest_positions(), as_writable_bytes(payload));
    if (result.is_finite) {
      frame.set_encoding(v1::VERTEX_ENCODING_DELTA_INT16);
      frame.set_scale(result.scale);
      is_encoded = true;
    }
  }
  if (!is_encoded) {  // float32, or a delta frame that cannot be quantized
    payload.resize(wire::float32_payload_size(vertex_count));
    wire::encode_float32(rig.vertices, as_writable_bytes(payload));
    frame.set_encoding(v1::VERTEX_ENCODING_FLOAT32);
    frame.set_scale(0.0f);
  }
  frame.set_publish_time_ns(realtime_ns());
  return serialized(rig.envelope);
}

// ---------------------------------------------------------------------------------------
// Control requests

std::shared_ptr<Server::Rig> Server::find_rig(std::uint32_t rig_id) const {
  std::lock_guard lock(registry_mutex_);
  const auto found = rigs_.find(rig_id);
  return found == rigs_.end() ? nullptr : found->second;
}

void Server::register_rig(const v1::RegisterRigRequest& request, v1::Reply& reply) {
  const std::string what = "register_rig '" + request.name() + "'";
  if (request.name().empty()) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT, "register_rig: empty rig name");
  }
  const bool is_upload = request.source_case() == v1::RegisterRigRequest::kUpload;
  if (!is_upload && request.source_case() != v1::RegisterRigRequest::kRigPath) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                      what + ": give a rig_path or an upload");
  }
  const std::string& uploaded = request.upload().rig_file();
  if (is_upload && uploaded.empty()) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT, what + ": the upload is empty");
  }
  if (is_upload && uploaded.size() > wire::kDefaultMaxMessageSize) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                      what + ": the upload has " + std::to_string(uploaded.size()) +
                          " bytes, more than Welcome.max_message_size " +
                          std::to_string(wire::kDefaultMaxMessageSize));
  }
  const auto existing_id = [this, &request]() -> std::uint32_t {  // under registry_mutex_
    for (const auto& [id, rig] : rigs_) {
      if (rig->name == request.name()) return id;
    }
    return 0;
  };
  const auto already_exists = [&](std::uint32_t id) {
    set_status(reply, v1::STATUS_CODE_ALREADY_EXISTS,
               "register_rig: a rig named '" + request.name() + "' exists (id " +
                   std::to_string(id) + ")");
  };
  std::uint32_t id = 0;
  {
    std::lock_guard lock(registry_mutex_);
    if (const std::uint32_t other = existing_id(); other != 0) return already_exists(other);
  }
  std::filesystem::path path;
  if (!is_upload) {
    path = request.rig_path();
    if (path.is_relative() && !options_.state_directory.empty())
      path = options_.state_directory / path;
    std::error_code file_error;
    if (!std::filesystem::is_regular_file(path, file_error)) {
      return set_status(reply, v1::STATUS_CODE_NOT_FOUND,
                        "register_rig: no rig file at '" + path.string() + "'");
    }
  }
  {
    std::lock_guard lock(registry_mutex_);
    id = next_rig_id_++;  // an id a failed registration takes is not reused
  }

  // The stage loads from the state directory's copy of the rig file, so what is stored
  // is what runs; without a state directory, from the given path or, for an upload, from
  // a temporary file that is removed once loaded.
  std::filesystem::path load_path = path;
  std::filesystem::path temporary;
  try {
    if (store_) {
      load_path = store_->rig_file_path(id);
      if (is_upload) {
        store_->store_rig_file(id, uploaded);
      } else {
        store_->copy_rig_file(id, path);
      }
    } else if (is_upload) {
      temporary =
          std::filesystem::temp_directory_path() /
          ("facerelayd-upload-" + std::to_string(::getpid()) + "-" + std::to_string(id) + ".rig");
      write_file_atomically(temporary, uploaded);
      load_path = temporary;
    }
  } catch (const std::exception& e) {
    return set_status(reply, v1::STATUS_CODE_INTERNAL,
                      what + ": cannot store the rig file: " + e.what());
  }
  const auto discard = [&] {
    std::error_code ignored;
    if (!temporary.empty()) std::filesystem::remove(temporary, ignored);
    if (store_) {
      try {
        store_->remove(id);
      } catch (const std::exception& e) {
        spdlog::error("{}: {}", what, e.what());
      }
    }
  };
  std::unique_ptr<RemapStage> stage;
  try {
    // Loading may take long; it runs on this session's strand, outside every lock.
    stage = factory_(load_path);
  } catch (const std::exception& e) {
    discard();
    if (is_upload) {
      return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                        what + ": the uploaded " + std::to_string(uploaded.size()) +
                            "-byte rig file is not a valid rig: " + e.what());
    }
    return set_status(reply, v1::STATUS_CODE_INTERNAL, what + ": " + e.what());
  }
  if (!temporary.empty()) {
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
  }
  if (!stage) {
    discard();
    return set_status(reply, v1::STATUS_CODE_INTERNAL, what + ": the rig loader returned nothing");
  }
  const std::size_t vertex_count = stage->vertex_count();
  auto rig = std::make_shared<Rig>(io_, id, request.name(), std::move(stage));
  rig->record.set_rig_id(id);
  rig->record.set_name(request.name());
  rig->record.set_rig_file(load_path.filename().string());
  rig->record.set_origin(is_upload ? std::string("upload") : path.string());
  if (store_) {
    try {
      store_->save(rig->record);
    } catch (const std::exception& e) {
      discard();
      return set_status(reply, v1::STATUS_CODE_INTERNAL,
                        what + ": cannot save the registry: " + e.what());
    }
    persist_next_rig_id(id + 1);
  }
  {
    std::lock_guard lock(registry_mutex_);
    if (const std::uint32_t other = existing_id(); other != 0) {  // registered meanwhile
      discard();
      return already_exists(other);
    }
    rigs_.emplace(id, rig);
  }
  spdlog::info("rig {} '{}': registered from {}, {} vertices", id, request.name(),
               is_upload ? "an upload of " + std::to_string(uploaded.size()) + " bytes"
                         : "'" + path.string() + "'",
               vertex_count);
  reply.mutable_register_rig()->set_rig_id(id);
  reply.mutable_register_rig()->set_vertex_count(static_cast<std::uint32_t>(vertex_count));
  set_status(reply, v1::STATUS_CODE_OK, what + ": rig " + std::to_string(id));
}

void Server::unregister_rig(const v1::UnregisterRigRequest& request, v1::Reply& reply) {
  std::shared_ptr<Rig> rig;
  {
    std::lock_guard lock(registry_mutex_);
    const auto found = rigs_.find(request.rig_id());
    if (found != rigs_.end()) {
      rig = std::move(found->second);
      rigs_.erase(found);
    }
  }
  if (!rig) {
    return set_status(reply, v1::STATUS_CODE_NOT_FOUND,
                      "unregister_rig: no rig " + std::to_string(request.rig_id()));
  }
  {
    std::lock_guard lock(rig->subscribers_mutex);
    rig->subscribers.clear();
  }
  std::string saved;
  {
    std::lock_guard lock(rig->record_mutex);
    rig->is_removed = true;
    if (store_) {
      try {
        store_->remove(rig->id);
      } catch (const std::exception& e) {
        spdlog::error("unregister_rig: rig {}: {}", rig->id, e.what());
        saved = std::string(" (but its files stay in the state directory: ") + e.what() + ")";
      }
    }
  }
  spdlog::info("rig {} '{}': unregistered", rig->id, rig->name);
  set_status(reply, v1::STATUS_CODE_OK, "unregister_rig: rig " + std::to_string(rig->id) + saved);
}

void Server::list_rigs(v1::Reply& reply) const {
  v1::ListRigsResult& result = *reply.mutable_list_rigs();
  std::lock_guard lock(registry_mutex_);
  for (const auto& [id, rig] : rigs_) {
    v1::RigInfo& info = *result.add_rigs();
    info.set_rig_id(id);
    info.set_name(rig->name);
    info.set_vertex_count(static_cast<std::uint32_t>(rig->stage->vertex_count()));
    info.set_source_id(rig->source_id.load());
    info.set_is_calibrated(rig->is_calibrated.load());
  }
  set_status(reply, v1::STATUS_CODE_OK, "list_rigs: " + std::to_string(rigs_.size()) + " rig(s)");
}

void Server::bind_source(const v1::BindSourceRequest& request, v1::Reply& reply) {
  if (request.source_id() == 0) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                      "bind_source: source id 0 means 'none'");
  }
  std::vector<std::shared_ptr<Rig>> bound;
  {
    std::lock_guard lock(registry_mutex_);
    for (std::uint32_t id : request.rig_ids()) {
      if (rigs_.find(id) == rigs_.end()) {
        return set_status(reply, v1::STATUS_CODE_NOT_FOUND,
                          "bind_source: no rig " + std::to_string(id));
      }
    }
    for (std::uint32_t id : request.rig_ids()) {
      bound.push_back(rigs_.at(id));
      bound.back()->source_id.store(request.source_id());
    }
  }
  std::string errors;
  for (const auto& rig : bound) {
    const std::string error =
        persist(*rig, [&](state::v1::RigRecord& r) { r.set_source_id(request.source_id()); });
    if (!error.empty()) errors += "; " + error;
  }
  if (!errors.empty()) {
    return set_status(reply, v1::STATUS_CODE_INTERNAL,
                      "bind_source: bound, but not saved in the state directory" + errors);
  }
  set_status(reply, v1::STATUS_CODE_OK,
             "bind_source: source " + std::to_string(request.source_id()) + " drives " +
                 std::to_string(request.rig_ids_size()) + " rig(s)");
}

void Server::subscribe(const std::shared_ptr<Session>& session, const v1::SubscribeRequest& request,
                       v1::Reply& reply) {
  v1::VertexEncoding encoding = request.encoding();
  if (encoding == v1::VERTEX_ENCODING_UNSPECIFIED) encoding = v1::VERTEX_ENCODING_FLOAT32;
  if (encoding != v1::VERTEX_ENCODING_FLOAT32 && encoding != v1::VERTEX_ENCODING_DELTA_INT16) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                      "subscribe: unknown encoding " + std::to_string(request.encoding()));
  }
  if (request.rig_ids().empty()) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT, "subscribe: no rig ids");
  }
  std::vector<std::shared_ptr<Rig>> rigs;
  for (std::uint32_t id : request.rig_ids()) {
    std::shared_ptr<Rig> rig = find_rig(id);
    if (!rig) {
      return set_status(reply, v1::STATUS_CODE_NOT_FOUND,
                        "subscribe: no rig " + std::to_string(id));
    }
    rigs.push_back(std::move(rig));
  }
  v1::SubscribeResult& result = *reply.mutable_subscribe();
  const std::weak_ptr<Session> weak = session;
  for (const auto& rig : rigs) {
    Subscription subscription;
    subscription.session_lifetime = session;
    subscription.session = session.get();
    subscription.deliver = [weak](std::shared_ptr<const std::string> bytes) {
      if (auto s = weak.lock()) s->deliver(std::move(bytes));
    };
    subscription.encoding = encoding;
    subscription.decimation = std::max<std::uint32_t>(request.decimation(), 1);
    {
      std::lock_guard lock(rig->subscribers_mutex);
      std::erase_if(rig->subscribers,
                    [&](const Subscription& s) { return s.session == session.get(); });
      rig->subscribers.push_back(std::move(subscription));
    }
    if (encoding == v1::VERTEX_ENCODING_DELTA_INT16) {
      v1::RigRestPose& rest = *result.add_rest_poses();
      rest.set_rig_id(rig->id);
      rest.set_vertex_count(static_cast<std::uint32_t>(rig->stage->vertex_count()));
      std::string& positions = *rest.mutable_positions();
      positions.resize(wire::float32_payload_size(rig->stage->vertex_count()));
      wire::encode_float32(rig->stage->rest_positions(), as_writable_bytes(positions));
    }
  }
  set_status(reply, v1::STATUS_CODE_OK, "subscribe: " + std::to_string(rigs.size()) + " rig(s)");
}

void Server::unsubscribe(const Session& session, const std::vector<std::uint32_t>& rig_ids) {
  for (std::uint32_t id : rig_ids) {
    if (std::shared_ptr<Rig> rig = find_rig(id)) {
      std::lock_guard lock(rig->subscribers_mutex);
      std::erase_if(rig->subscribers, [&](const Subscription& s) { return s.session == &session; });
    }
  }
}

bool Server::calibrate_actor(const std::shared_ptr<Session>& session,
                             const v1::CalibrateActorRequest& request, v1::Reply& reply) {
  const std::string what = "calibrate_actor: source " + std::to_string(request.source_id());
  std::shared_ptr<const MarkerSample> sample;
  {
    std::lock_guard lock(ingest_mutex_);
    if (request.neutral_case() == v1::CalibrateActorRequest::kFrame) {
      v1::MarkerFrame frame = request.frame();
      frame.set_source_id(request.source_id());
      sample = checked_sample(frame);
      if (!sample) {
        set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                   what + ": the given frame does not match the source's description");
        return false;
      }
    } else {
      const auto found = sources_.find(request.source_id());
      if (found == sources_.end() || !found->second.newest) {
        set_status(reply, v1::STATUS_CODE_FAILED_PRECONDITION, what + ": no frame received yet");
        return false;
      }
      sample = found->second.newest;
    }
  }
  std::vector<std::shared_ptr<Rig>> rigs;
  {
    std::lock_guard lock(registry_mutex_);
    for (const auto& [id, rig] : rigs_) {
      if (rig->source_id.load() == request.source_id()) rigs.push_back(rig);
    }
  }
  if (rigs.empty()) {
    set_status(reply, v1::STATUS_CODE_FAILED_PRECONDITION, what + ": no rig is bound to it");
    return false;
  }
  std::uint32_t valid = 0;
  for (std::uint8_t v : sample->validity) valid += v != 0;
  reply.mutable_calibrate_actor()->set_source_sequence(
      request.neutral_case() == v1::CalibrateActorRequest::kFrame ? 0 : sample->sequence);
  reply.mutable_calibrate_actor()->set_valid_marker_count(valid);

  // Each rig calibrates on its strand, so in order with the frames posted before and
  // after; the last one to finish sends the reply.
  auto join = std::make_shared<CalibrationJoin>();
  join->session = session;
  join->reply = reply;
  join->remaining = rigs.size();
  for (const auto& rig : rigs) {
    asio::post(rig->strand, [this, rig, sample, join, what] {
      try {
        gather_markers(*rig, *sample);
        rig->stage->calibrate(rig->markers, rig->validity);
        rig->is_calibrated = true;
        const std::string error = persist(*rig, [&](state::v1::RigRecord& r) {
          state::v1::Calibration& c = *r.mutable_calibration();
          c.Clear();
          c.set_source_id(sample->description->source_id);
          for (const std::string& name : sample->description->marker_names)
            c.add_marker_names(name);
          for (float x : sample->positions) c.add_positions(x);
          c.set_validity(std::string(sample->validity.begin(), sample->validity.end()));
        });
        if (!error.empty()) throw std::runtime_error("calibrated, but not saved: " + error);
      } catch (const std::exception& e) {
        std::lock_guard lock(join->errors_mutex);
        join->errors += (join->errors.empty() ? "" : "; ") + std::string("rig ") +
                        std::to_string(rig->id) + ": " + e.what();
      }
      if (join->remaining.fetch_sub(1) != 1) return;
      std::lock_guard lock(join->errors_mutex);
      if (join->errors.empty()) {
        set_status(join->reply, v1::STATUS_CODE_OK, what + ": calibrated");
      } else {
        join->reply.clear_result();
        set_status(join->reply, v1::STATUS_CODE_INVALID_ARGUMENT, what + ": " + join->errors);
      }
      join->session->send_reply(std::move(join->reply));
    });
  }
  return true;
}

// ---------------------------------------------------------------------------------------
// Persistence

std::shared_ptr<const Server::MarkerSample> Server::calibration_sample(
    const state::v1::Calibration& calibration) {
  const auto marker_count = static_cast<std::size_t>(calibration.marker_names_size());
  if (static_cast<std::size_t>(calibration.positions_size()) != 3 * marker_count ||
      calibration.validity().size() != marker_count) {
    throw std::invalid_argument("the saved neutral has " +
                                std::to_string(calibration.positions_size()) + " coordinates and " +
                                std::to_string(calibration.validity().size()) +
                                " validity bytes for " + std::to_string(marker_count) + " markers");
  }
  auto description = std::make_shared<Description>();
  description->source_id = calibration.source_id();
  description->marker_names.assign(calibration.marker_names().begin(),
                                   calibration.marker_names().end());
  auto sample = std::make_shared<MarkerSample>();
  sample->description = std::move(description);
  sample->positions.assign(calibration.positions().begin(), calibration.positions().end());
  sample->validity.assign(calibration.validity().begin(), calibration.validity().end());
  return sample;
}

void Server::restore_registry() {
  StoredRegistry stored = store_->load();
  next_rig_id_ = stored.next_rig_id;
  saved_next_rig_id_ = stored.next_rig_id;
  for (state::v1::RigRecord& record : stored.rigs) {
    const std::filesystem::path file =
        store_->rig_file_path(record.rig_id()).parent_path() / record.rig_file();
    const std::string what =
        "state directory: rig " + std::to_string(record.rig_id()) + " '" + record.name() + "'";
    std::unique_ptr<RemapStage> stage;
    try {
      stage = factory_(file);
    } catch (const std::exception& e) {
      spdlog::error("{}: skipped, its rig file '{}' does not load: {}", what, file.string(),
                    e.what());
      continue;
    }
    if (!stage) {
      spdlog::error("{}: skipped, the rig loader returned nothing", what);
      continue;
    }
    auto rig = std::make_shared<Rig>(io_, record.rig_id(), record.name(), std::move(stage));
    rig->source_id.store(record.source_id());
    if (record.has_calibration()) {
      try {
        const auto sample = calibration_sample(record.calibration());
        gather_markers(*rig, *sample);
        rig->stage->calibrate(rig->markers, rig->validity);
        rig->is_calibrated = true;
      } catch (const std::exception& e) {
        spdlog::error("{}: loaded uncalibrated, its saved neutral does not apply: {}", what,
                      e.what());
      }
    }
    rig->record = std::move(record);
    spdlog::info("{}: restored, source {}, {}", what, rig->source_id.load(),
                 rig->is_calibrated ? "calibrated" : "not calibrated");
    rigs_.emplace(rig->id, std::move(rig));
  }
}

std::string Server::persist(Rig& rig, const std::function<void(state::v1::RigRecord&)>& change) {
  if (!store_) return {};
  std::lock_guard lock(rig.record_mutex);
  if (rig.is_removed) return {};
  change(rig.record);
  try {
    store_->save(rig.record);
  } catch (const std::exception& e) {
    spdlog::error("rig {} '{}': {}", rig.id, rig.name, e.what());
    return e.what();
  }
  return {};
}

void Server::persist_next_rig_id(std::uint32_t next_rig_id) {
  std::lock_guard lock(header_mutex_);
  if (next_rig_id <= saved_next_rig_id_) return;
  state::v1::RegistryHeader header;
  header.set_next_rig_id(next_rig_id);
  try {
    store_->save(header);
    saved_next_rig_id_ = next_rig_id;
  } catch (const std::exception& e) {
    spdlog::error("{}: {}", kServerName, e.what());
  }
}

std::string Server::metrics_text() const {
  MetricsText m;
  m.family("facerelay_uptime_seconds", "gauge", "Seconds since the daemon started.");
  m.sample("facerelay_uptime_seconds", "",
           std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time_).count());

  m.family("facerelay_marker_frames_received_total", "counter",
           "Marker frames received per source that matched its description.");
  {
    std::lock_guard lock(ingest_mutex_);
    for (const auto& [id, source] : sources_) {
      m.sample("facerelay_marker_frames_received_total",
               MetricsText::label("source_id", std::to_string(id)),
               static_cast<double>(source.frames_received));
    }
  }

  m.family("facerelay_drops_total", "counter",
           "Inputs dropped (or, for nan_positions, markers ignored) by reason, and frames a "
           "full subscriber queue dropped (reason subscriber_queue).");
  for (std::size_t i = 0; i < static_cast<std::size_t>(BadInput::kCount); ++i) {
    const auto reason = static_cast<BadInput>(i);
    m.sample("facerelay_drops_total", MetricsText::label("reason", bad_input_name(reason)),
             static_cast<double>(bad_input_count(reason)));
  }
  m.sample("facerelay_drops_total", MetricsText::label("reason", "subscriber_queue"),
           static_cast<double>(subscriber_queue_drops_.load(std::memory_order_relaxed)));

  m.family("facerelay_vertex_frames_total", "counter", "Vertex frames produced per rig.");
  {
    std::lock_guard lock(registry_mutex_);
    for (const auto& [id, rig] : rigs_) {
      m.sample("facerelay_vertex_frames_total",
               MetricsText::label("rig_id", std::to_string(id)) + "," +
                   MetricsText::label("rig", rig->name),
               static_cast<double>(rig->frames_applied.load(std::memory_order_relaxed)));
    }
  }

  std::vector<std::shared_ptr<Session>> subscribers;
  {
    std::lock_guard lock(sessions_mutex_);
    for (const auto& weak : sessions_) {
      if (auto session = weak.lock(); session && session->is_subscriber())
        subscribers.push_back(std::move(session));
    }
  }
  std::vector<std::pair<std::string, v1::SubscriberStats>> rows;
  for (const auto& session : subscribers)
    rows.emplace_back(session->metric_labels(), session->stats());
  m.family("facerelay_subscriber_frames_sent_total", "counter",
           "Vertex frames written to each subscriber's socket.");
  for (const auto& [labels, stats] : rows) {
    m.sample("facerelay_subscriber_frames_sent_total", labels,
             static_cast<double>(stats.frames_sent()));
  }
  m.family("facerelay_subscriber_frames_dropped_total", "counter",
           "Vertex frames dropped from each subscriber's full queue (oldest first).");
  for (const auto& [labels, stats] : rows) {
    m.sample("facerelay_subscriber_frames_dropped_total", labels,
             static_cast<double>(stats.frames_dropped()));
  }
  m.family("facerelay_subscriber_queue_frames", "gauge",
           "Vertex frames waiting in each subscriber's queue: its lag.");
  for (std::size_t i = 0; i < rows.size(); ++i) {
    m.sample("facerelay_subscriber_queue_frames", rows[i].first,
             static_cast<double>(subscribers[i]->queued()));
  }

  m.family("facerelay_stage_latency_seconds", "histogram",
           "Per-frame latency by stage: queue (ingest to apply start), apply, encode (one "
           "encoding of a vertex frame), write (handed to a subscriber to written to its socket).");
  m.histogram("facerelay_stage_latency_seconds", MetricsText::label("stage", "queue"),
              queue_latency_);
  m.histogram("facerelay_stage_latency_seconds", MetricsText::label("stage", "apply"),
              apply_latency_);
  m.histogram("facerelay_stage_latency_seconds", MetricsText::label("stage", "encode"),
              encode_latency_);
  m.histogram("facerelay_stage_latency_seconds", MetricsText::label("stage", "write"),
              write_latency_);
  return m.text();
}

v1::GetStatsResult Server::stats() const {
  v1::GetStatsResult result;
  result.set_uptime_ns(
      static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                     std::chrono::steady_clock::now() - start_time_)
                                     .count()));
  {
    std::lock_guard lock(ingest_mutex_);
    for (const auto& [id, source] : sources_) {
      v1::SourceStats& stats = *result.add_sources();
      const wire::SequenceCounters& counters = source.tracker.counters();
      stats.set_source_id(id);
      stats.set_frames_received(source.frames_received);
      stats.set_frames_in_order(counters.in_order);
      stats.set_gaps(counters.gaps);
      stats.set_frames_missing(counters.missing);
      stats.set_frames_duplicate(counters.duplicates);
      stats.set_frames_late(counters.late);
      stats.set_restarts(counters.restarts);
      stats.set_markers_invalid(source.markers_invalid);
    }
    // Datagrams that name no source (unparseable ones, fragments) are reported under
    // source id 0, which no capture source uses.
    v1::SourceStats& unattributed = *result.add_sources();
    unattributed.set_source_id(0);
    unattributed.set_datagrams_malformed(bad_input_count(BadInput::kMalformedDatagram));
    const wire::ReassemblerCounters& fragments = reassembler_.counters();
    unattributed.set_fragmented_completed(fragments.completed);
    unattributed.set_fragments_duplicate(fragments.duplicate_fragments);
    unattributed.set_fragmented_expired(fragments.expired_incomplete +
                                        fragments.evicted_incomplete);
    unattributed.set_fragments_malformed(fragments.malformed);
  }
  {
    std::lock_guard lock(registry_mutex_);
    for (const auto& [id, rig] : rigs_) {
      v1::RigStats& stats = *result.add_rigs();
      stats.set_rig_id(id);
      stats.set_frames_applied(rig->frames_applied.load());
      std::vector<std::uint64_t> times;
      {
        std::lock_guard times_lock(rig->apply_times_mutex);
        times = rig->apply_times_ns;
      }
      if (!times.empty()) {
        std::sort(times.begin(), times.end());
        stats.set_apply_time_p50_ns(times[times.size() / 2]);
        stats.set_apply_time_p99_ns(times[std::min(times.size() - 1, times.size() * 99 / 100)]);
      }
    }
  }
  std::lock_guard lock(sessions_mutex_);
  for (const auto& weak : sessions_) {
    if (auto session = weak.lock(); session && session->is_subscriber()) {
      *result.add_subscribers() = session->stats();
    }
  }
  return result;
}

}  // namespace facerelay::server
