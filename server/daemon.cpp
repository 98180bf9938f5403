#include "server/daemon.h"

#include <sys/resource.h>
#include <cstdlib>

#include <algorithm>
#include <charconv>
#include <fstream>
#include <sstream>
#include <system_error>
#include <thread>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/asio/post.hpp>

#include "core/curve_markers.h"
#include "core/errors.h"
#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "proto/wire/live_link_face_packet.h"
#include "server/metrics.h"
#ifdef FACERELAY_HAS_NATS
#include "server/cluster_node.h"
#include "server/nats_bus.h"
#include "server/remote_source.h"
#endif
#include "server/session.h"
#include "server/tcp_session.h"
#include "server/websocket_session.h"

namespace facerelay::server {

namespace asio = boost::asio;
using boost::asio::ip::tcp;
using boost::asio::ip::udp;
using boost::system::error_code;

namespace {

constexpr std::string_view kServerName = "facerelayd";

constexpr auto kMaxAcceptBackoff = std::chrono::milliseconds(1000);
constexpr auto kFirstAcceptBackoff = std::chrono::milliseconds(10);

// The NatNet client of `options.natnet_server` ("HOST" or "HOST:PORT").
std::unique_ptr<NatnetClient> make_natnet_client(boost::asio::io_context& io,
                                                 const ServerOptions& options, Ingest& ingest,
                                                 BadInputCounters& bad_input) {
  if (options.natnet_mapping.empty()) {
    throw OptionsError("natnet_server " + options.natnet_server +
                       " needs natnet_mapping, the mapping file (README, OptiTrack NatNet)");
  }
  NatnetClientOptions o;
  o.server_address = options.natnet_server;
  const std::size_t colon = options.natnet_server.rfind(':');
  if (colon != std::string::npos && options.natnet_server.find(':') == colon) {
    o.server_address = options.natnet_server.substr(0, colon);
    const std::string port = options.natnet_server.substr(colon + 1);
    unsigned value = 0;
    const auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
    if (port.empty() || ec != std::errc() || end != port.data() + port.size() || value == 0 ||
        value > 65535) {
      throw OptionsError("natnet_server: '" + port + "' is not a port in [1, 65535]");
    }
    o.command_port = static_cast<std::uint16_t>(value);
  }
  o.local_address = options.bind_address;
  o.multicast_group = options.natnet_multicast_group;
  o.data_port = options.natnet_data_port;
  o.source_id = options.natnet_source_id;
  o.stale_timeout = options.natnet_stale_timeout;
  o.mapping = read_natnet_mapping(options.natnet_mapping);
  return std::make_unique<NatnetClient>(io, std::move(o), ingest, bad_input);
}

ServerOptions normalized(ServerOptions options) {
  options.worker_threads = std::max<std::size_t>(options.worker_threads, 1);
  options.subscriber_queue_depth = std::max<std::size_t>(options.subscriber_queue_depth, 1);
  options.max_connections = std::max<std::size_t>(options.max_connections, 1);
  return options;
}

std::string control_token(const std::filesystem::path& file) {
  if (file.empty()) return {};
  std::ifstream in(file);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in) throw IoError("facerelayd: the control token file cannot be read");
  std::string token = text.str();
  const auto first = token.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) throw IoError("facerelayd: the control token file is empty");
  token = token.substr(first, token.find_last_not_of(" \t\r\n") - first + 1);
  if (token.size() < 16) {
    spdlog::warn("{}: the control token has {} characters; use at least 16 random ones",
                 kServerName, token.size());
  }
  return token;
}

SessionLimits session_limits(const ServerOptions& options) {
  SessionLimits limits;
  limits.max_message_size = options.max_message_size;
  limits.max_upload_size = options.max_upload_size;
  limits.max_buffered_bytes = options.max_buffered_bytes;
  limits.max_reply_bytes = options.max_reply_bytes;
  limits.handshake_timeout = options.handshake_timeout;
  limits.message_timeout = options.message_timeout;
  limits.idle_timeout = options.idle_timeout;
  limits.control_token = control_token(options.control_token_file);
  return limits;
}

// Canonical, so that confinement compares resolved paths. \throw IoError when it is set
// but is no folder.
std::filesystem::path canonical_rig_directory(const std::filesystem::path& directory) {
  if (directory.empty()) return {};
  std::error_code ec;
  std::filesystem::path canonical = std::filesystem::canonical(directory, ec);
  if (ec || !std::filesystem::is_directory(canonical, ec)) {
    throw IoError("facerelayd: the rig directory '" + directory.string() + "' is no folder");
  }
  return canonical;
}

// A private folder for staging uploads when nothing persists: mkdtemp, mode 0700.
std::filesystem::path private_staging_directory() {
  std::string pattern = (std::filesystem::temp_directory_path() / "facerelayd-XXXXXX").string();
  if (::mkdtemp(pattern.data()) == nullptr) {
    throw IoError("facerelayd: cannot create a private staging folder: " +
                  std::generic_category().message(errno));
  }
  return pattern;
}

// The face kit's marker synthesis for the Live Link Face port: the model, the layout and
// the actor of the options, the datagram's 61 curves, head motion from the head curves.
std::shared_ptr<const CurveMarkers> face_kit_markers(const ServerOptions& options) {
  const std::filesystem::path& kit = options.face_kit_directory;
  const std::filesystem::path layout_path =
      options.face_kit_layout.empty() ? kit / "markers/ict39.json" : options.face_kit_layout;
  const std::filesystem::path actor_path =
      options.face_kit_actor.empty() ? kit / "identities/actor.obj" : options.face_kit_actor;
  const FaceModel model(kit);
  const MarkerLayout layout = read_marker_layout(layout_path);
  const Vertices actor = read_obj_vertices(actor_path);
  std::vector<std::string> curves;
  for (const std::string_view name : wire::live_link_face_curve_names()) curves.emplace_back(name);
  auto markers =
      std::make_shared<const CurveMarkers>(model, layout, actor, curves, HeadMotion::Take);
  spdlog::info("{}: Live Link Face through the face kit: {} markers of layout '{}', actor {}",
               kServerName, markers->marker_count(), layout.name, actor_path.filename().string());
  return markers;
}

// The source ids of the Live Link Face devices (their frames carry curves), or none
// without a Live Link Face port.
std::function<bool(std::uint32_t)> live_link_face_sources(const ServerOptions& options) {
  if (!options.live_link_face_port) return nullptr;
  return [first = options.live_link_face_source_id, count = options.live_link_face_max_devices](
             std::uint32_t source_id) { return source_id >= first && source_id - first < count; };
}

}  // namespace

Server::Server(ServerOptions options, RemapStageFactory factory, RigFileCheck rig_file_check)
    : options_(normalized(std::move(options))),
      start_time_(std::chrono::steady_clock::now()),
      limits_(session_limits(options_)),
      staging_{options_.state_directory.empty() ? private_staging_directory()
                                                : std::filesystem::path()},
      io_(static_cast<int>(options_.worker_threads)),
      writer_(options_.state_directory),
      ingest_(
          bad_input_,
          [this](const std::shared_ptr<const MarkerSample>& sample) {
            rigs_.dispatch(sample);
            markers_.forward(sample);
#ifdef FACERELAY_HAS_NATS
            if (nats_ && !sample->is_remote) nats_->publish_markers(sample);
            if (remote_ && !sample->is_remote) remote_->note_local(sample->description->source_id);
#endif
          },
          IngestOptions{&neutrals_, options_.marker_range_factor, options_.max_marker_coordinate_m,
                        options_.max_sequence_jump,
                        options_.marker_filter == MarkerFilter::one_euro
                            ? std::optional<OneEuroOptions>(options_.marker_filter_options)
                            : std::nullopt}),
      control_(ControlContext{
          io_, rigs_, neutrals_, ingest_, writer_, std::move(factory),
          RigChannelContext{bad_input_, latencies_},
          options_.state_directory.empty() ? std::filesystem::path()
                                           : std::filesystem::absolute(options_.state_directory),
          canonical_rig_directory(options_.rig_directory), options_.max_rig_file_size,
          options_.max_upload_size, std::move(rig_file_check), staging_.path,
          [this] { return stats(); }, &markers_, live_link_face_sources(options_)}),
      strand_(asio::make_strand(io_)),
      signals_(io_, SIGINT, SIGTERM),
      acceptor_(strand_),
      accept_timer_(strand_),
      udp_socket_(strand_),
      udp_buffer_(64 * 1024) {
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

  if (options_.live_link_face_port) {
    check_options(options_);
    live_link_face_ = std::make_unique<LiveLinkFaceListener>(
        io_, udp::endpoint(address, *options_.live_link_face_port), face_kit_markers(options_),
        ingest_, bad_input_,
        LiveLinkFaceOptions{options_.live_link_face_source_id, options_.live_link_face_max_devices,
                            options_.live_link_face_timeout});
    spdlog::info("{}: Live Link Face on UDP {}:{}, devices from source id {}", kServerName,
                 options_.bind_address, live_link_face_->port(), options_.live_link_face_source_id);
  }
  if (!options_.natnet_server.empty())
    natnet_ = make_natnet_client(io_, options_, ingest_, bad_input_);

  HttpRoutes routes;
  routes.metrics = [this] { return metrics_text(); };
  if (!options_.viewer_directory.empty()) {
    routes.viewer = std::make_shared<const StaticFiles>(options_.viewer_directory);
  }
  routes.upgrade = [this](boost::beast::tcp_stream& stream,
                          boost::beast::http::request<boost::beast::http::string_body>& request) {
    return accept_websocket(stream, request);
  };
  const bool has_viewer = routes.viewer != nullptr;
  http_ = std::make_unique<HttpEndpoint>(io_, tcp::endpoint(address, options_.metrics_port),
                                         std::move(routes), &bad_input_);
  metrics_port_ = http_->port();

  if (!options_.nats.empty()) {
#ifdef FACERELAY_HAS_NATS
    nats_ = std::make_shared<NatsBus>(
        NatsBusOptions{options_.nats, std::string(kServerName), options_.nats_max_pending_bytes,
                       options_.nats_encodings, options_.nats_node},
        control_, bad_input_);
    rigs_.set_on_added(
        [bus = nats_.get()](const std::shared_ptr<RigChannel>& rig) { bus->add_rig(rig); });
    if (!options_.nats_node.empty()) start_cluster();
#else
    throw OptionsError("nats " + options_.nats +
                       ": this facerelayd was built without NATS (install libnats-dev and "
                       "configure again)");
#endif
  }
  control_.restore();
  const bool is_loopback = address.is_loopback();
  if (!limits_.control_token.empty()) {
    spdlog::info("{}: control requests need the control token (Hello.control_token)", kServerName);
  } else if (is_loopback) {
    spdlog::info("{}: no control token: control requests only from loopback peers", kServerName);
  } else {
    spdlog::warn(
        "{}: bound to {}, reachable beyond this host, without a control token: control "
        "requests are served from loopback peers only (set --control-token-file to allow "
        "others), but anyone who reaches the ports can send marker frames, which are not "
        "authenticated; put TLS in front for traffic over a network (README, Security)",
        kServerName, options_.bind_address);
  }
  if (!is_loopback && !limits_.control_token.empty()) {
    spdlog::warn(
        "{}: bound to {}, reachable beyond this host: the control token travels in "
        "clear text unless a TLS tunnel carries it (README, Security)",
        kServerName, options_.bind_address);
  }
  rlimit files{};
  if (::getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur != RLIM_INFINITY &&
      files.rlim_cur < options_.max_connections + 64) {
    spdlog::warn(
        "{}: the descriptor limit ({}) is below max_connections ({}) plus 64; lower "
        "max_connections or raise ulimit -n",
        kServerName, files.rlim_cur, options_.max_connections);
  }
  spdlog::info(
      "{}: TCP {}:{}, UDP {}:{}, HTTP http://{}:{}/ (metrics, WebSocket /ws, viewer {}), {} "
      "worker thread(s)",
      kServerName, options_.bind_address, tcp_port_, options_.bind_address, udp_port_,
      options_.bind_address, metrics_port_, has_viewer ? "served" : "not installed",
      options_.worker_threads);
}

#ifdef FACERELAY_HAS_NATS
void Server::start_cluster() {
  remote_ = std::make_shared<RemoteSources>(
      nats_->connection(),
      RemoteSourceSinks{[this](const v1::StreamDescription& d) { ingest_.description(d); },
                        [this](const v1::MarkerFrame& f) { ingest_.frame(f, {}, true); }},
      bad_input_);
  ClusterHost host;
  host.adopt = [this](const state::v1::RigRecord& record, std::shared_ptr<const std::string> bytes,
                      std::uint64_t last_sequence, std::string& error) {
    return control_.adopt_rig(record, std::move(bytes), last_sequence, error);
  };
  host.drop = [this](std::uint32_t rig_id) { return control_.drop_rig(rig_id); };
  host.find = [this](std::uint32_t rig_id) { return rigs_.find(rig_id); };
  host.actor = [this](const state::v1::ActorRecord& record) { control_.apply_actor(record); };
  host.has_neutral = [this](std::uint32_t source_id) {
    return neutrals_.find(source_id) != nullptr;
  };
  cluster_ = std::make_shared<ClusterNode>(
      nats_->connection(), ClusterNodeOptions{options_.nats_node, options_.nats_lease},
      std::move(host), remote_.get());
  writer_.set_cluster(cluster_.get());
  nats_->set_cluster_list_rigs(
      [cluster = cluster_.get()](v1::Reply& reply) { cluster->list_rigs(reply); });
}
#endif

Server::~Server() { writer_.stop(); }

Server::StagingFolder::~StagingFolder() {
  if (path.empty()) return;
  std::error_code ignored;
  std::filesystem::remove_all(path, ignored);
}

void Server::run(std::function<void()> on_serving) {
  asio::post(strand_, [this, on_serving = std::move(on_serving)] {
    if (is_stopping_) return;  // stop() came first: start nothing
    do_await_signal();
    do_accept();
    do_receive();
    if (live_link_face_) live_link_face_->start();
    http_->start();
    if (natnet_) natnet_->start();
    if (on_serving) on_serving();
  });
  std::vector<std::thread> threads;
  for (std::size_t i = 1; i < options_.worker_threads; ++i) {
    threads.emplace_back([this] { io_.run(); });
  }
  io_.run();
  for (std::thread& thread : threads) thread.join();
  writer_.stop();  // the queued registry writes finish before run() returns
  spdlog::info("{}: stopped", kServerName);
}

void Server::stop() {
  asio::post(strand_, [this] {
    if (is_stopping_) return;
    is_stopping_ = true;
    spdlog::info("{}: stopping", kServerName);
    error_code ignored;
    acceptor_.close(ignored);
    accept_timer_.cancel();
    udp_socket_.close(ignored);
    if (live_link_face_) live_link_face_->stop();
    signals_.cancel(ignored);
    http_->stop();
    if (natnet_) natnet_->stop();
    std::vector<std::shared_ptr<Session>> sessions = live_sessions();
    {
      std::lock_guard lock(sessions_mutex_);
      sessions_.clear();
      websocket_sessions_.clear();
      is_closing_sessions_ = true;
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
          // Out of descriptors (EMFILE, ENFILE) or memory: retrying at once would spin.
          accept_backoff_ = std::clamp(2 * accept_backoff_, kFirstAcceptBackoff, kMaxAcceptBackoff);
          bad_input_.report(BadInput::kAcceptError,
                            std::string(kServerName) + ": accept: " + ec.message() +
                                "; retrying in " + std::to_string(accept_backoff_.count()) + " ms");
          accept_timer_.expires_after(accept_backoff_);
          accept_timer_.async_wait([this](error_code timer_error) {
            if (!timer_error && !is_stopping_) do_accept();
          });
          return;
        }
        accept_backoff_ = std::chrono::milliseconds(0);
        std::shared_ptr<Session> session;
        std::shared_ptr<Session> evicted;
        std::size_t open = 0;
        {
          std::lock_guard lock(sessions_mutex_);
          std::erase_if(sessions_, [](const std::weak_ptr<Session>& s) { return s.expired(); });
          open = sessions_.size();
          if (open >= options_.max_connections) {
            // The oldest connection that has not said Hello yet makes room: idle
            // connections cannot keep a real client out.
            for (auto it = sessions_.begin(); it != sessions_.end(); ++it) {
              auto live = it->lock();
              if (live && live->is_handshaking()) {
                evicted = std::move(live);
                sessions_.erase(it);
                break;
              }
            }
          }
          if (open < options_.max_connections || evicted) {
            session = std::make_shared<TcpSession>(
                std::move(socket),
                SessionContext{ingest_, control_, bad_input_, latencies_, subscriber_queue_drops_,
                               options_.subscriber_queue_depth, limits_, buffered_bytes_});
            sessions_.push_back(session);
          }
        }
        if (evicted) {
          evicted->stop();
          bad_input_.report(BadInput::kConnectionLimit,
                            std::string(kServerName) + ": " + std::to_string(open) +
                                " connections open, the oldest without a Hello closed");
        }
        if (session) {
          session->start();
        } else {
          refuse_connection(std::move(socket), open);
        }
        do_accept();
      }));
}

// One small reply written without waiting (a full socket buffer loses it), then closed.
void Server::refuse_connection(tcp::socket socket, std::size_t open) {
  error_code ec;
  const tcp::endpoint peer = socket.remote_endpoint(ec);
  const std::string message = std::string(kServerName) + ": " + std::to_string(open) +
                              " connections are open, max_connections " +
                              std::to_string(options_.max_connections) + "; try again later";
  bad_input_.report(BadInput::kConnectionLimit,
                    (ec ? std::string("a peer") : peer.address().to_string()) + ": " + message);
  v1::Envelope refusal;
  refusal.mutable_reply()->set_request_id(0);
  refusal.mutable_reply()->set_status(v1::STATUS_CODE_RESOURCE_EXHAUSTED);
  refusal.mutable_reply()->set_message(message);
  std::string bytes;
  wire::append_delimited(refusal, bytes);
  socket.non_blocking(true, ec);
  socket.write_some(asio::buffer(bytes), ec);
  socket.shutdown(tcp::socket::shutdown_both, ec);
  socket.close(ec);
}

std::size_t Server::session_count() const {
  std::lock_guard lock(sessions_mutex_);
  return static_cast<std::size_t>(std::count_if(sessions_.begin(), sessions_.end(),
                                                [](const auto& s) { return !s.expired(); }));
}

std::size_t Server::websocket_count() const {
  std::lock_guard lock(sessions_mutex_);
  return static_cast<std::size_t>(std::count_if(websocket_sessions_.begin(),
                                                websocket_sessions_.end(),
                                                [](const auto& s) { return !s.expired(); }));
}

// On the HTTP connection's strand, which the WebSocket session keeps.
bool Server::accept_websocket(
    boost::beast::tcp_stream& stream,
    boost::beast::http::request<boost::beast::http::string_body>& request) {
  std::shared_ptr<Session> session;
  std::size_t open = 0;
  {
    std::lock_guard lock(sessions_mutex_);
    std::erase_if(websocket_sessions_, [](const std::weak_ptr<Session>& s) { return s.expired(); });
    open = websocket_sessions_.size();
    if (is_closing_sessions_) return false;
    if (open < options_.max_websocket_connections) {
      session = std::make_shared<WebSocketSession>(
          std::move(stream), std::move(request),
          SessionContext{ingest_, control_, bad_input_, latencies_, subscriber_queue_drops_,
                         options_.subscriber_queue_depth, limits_, buffered_bytes_});
      websocket_sessions_.push_back(session);
    }
  }
  if (!session) {
    bad_input_.report(BadInput::kConnectionLimit,
                      std::string(kServerName) + ": " + std::to_string(open) +
                          " WebSocket connections are open, max_websocket_connections " +
                          std::to_string(options_.max_websocket_connections) + "; refused");
    return false;
  }
  session->start();
  return true;
}

void Server::do_receive() {
  udp_socket_.async_receive_from(asio::buffer(udp_buffer_), udp_sender_,
                                 asio::bind_executor(strand_, [this](error_code ec, std::size_t n) {
                                   if (ec == asio::error::operation_aborted || is_stopping_) return;
                                   if (ec) {
                                     spdlog::warn("{}: UDP receive: {}", kServerName, ec.message());
                                   } else {
                                     ingest_.datagram(std::string_view(udp_buffer_.data(), n));
                                   }
                                   do_receive();
                                 }));
}

std::vector<std::shared_ptr<Session>> Server::live_sessions() const {
  std::vector<std::shared_ptr<Session>> sessions;
  std::lock_guard lock(sessions_mutex_);
  for (const auto& weak : sessions_) {
    if (auto session = weak.lock()) sessions.push_back(std::move(session));
  }
  for (const auto& weak : websocket_sessions_) {
    if (auto session = weak.lock()) sessions.push_back(std::move(session));
  }
  return sessions;
}

std::string Server::metrics_text() const {
  MetricsText m;
  m.family("facerelay_uptime_seconds", "gauge", "Seconds since the daemon started.");
  m.sample("facerelay_uptime_seconds", "",
           std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time_).count());
  ingest_.add_metrics(m);
  if (natnet_) natnet_->add_metrics(m);
#ifdef FACERELAY_HAS_NATS
  if (nats_) nats_->add_metrics(m);
  if (cluster_) cluster_->add_metrics(m);
#endif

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
  rigs_.add_metrics(m);

  std::vector<std::shared_ptr<Session>> subscribers = live_sessions();
  std::erase_if(subscribers, [](const auto& session) { return !session->is_subscriber(); });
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
  m.family("facerelay_subscriber_frames_superseded_total", "counter",
           "Vertex frames replaced by a newer one while the subscriber's frames_in_flight were "
           "unacknowledged (flow control it asked for).");
  for (const auto& [labels, stats] : rows) {
    m.sample("facerelay_subscriber_frames_superseded_total", labels,
             static_cast<double>(stats.frames_superseded()));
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
              latencies_.queue);
  m.histogram("facerelay_stage_latency_seconds", MetricsText::label("stage", "apply"),
              latencies_.apply);
  m.histogram("facerelay_stage_latency_seconds", MetricsText::label("stage", "encode"),
              latencies_.encode);
  m.histogram("facerelay_stage_latency_seconds", MetricsText::label("stage", "write"),
              latencies_.write);
  if (live_link_face_) {
    // Datagram arrival to its frame handed to ingest: decode and the face kit's markers.
    m.histogram("facerelay_stage_latency_seconds", MetricsText::label("stage", "live_link_face"),
                live_link_face_->latency());
    live_link_face_->add_metrics(m);
  }
  return m.text();
}

v1::GetStatsResult Server::stats() const {
  v1::GetStatsResult result;
  result.set_uptime_ns(
      static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                     std::chrono::steady_clock::now() - start_time_)
                                     .count()));
  ingest_.add_stats(result);
  for (const auto& rig : rigs_.all()) *result.add_rigs() = rig->stats();
  for (const auto& session : live_sessions()) {
    if (session->is_subscriber()) *result.add_subscribers() = session->stats();
  }
  return result;
}

}  // namespace facerelay::server
