#include "server/daemon.h"

#include <algorithm>
#include <thread>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/asio/post.hpp>

#include "server/metrics.h"
#include "server/session.h"

namespace facerelay::server {

namespace asio = boost::asio;
using boost::asio::ip::tcp;
using boost::asio::ip::udp;
using boost::system::error_code;

namespace {

constexpr std::string_view kServerName = "facerelayd";

ServerOptions normalized(ServerOptions options) {
  options.worker_threads = std::max<std::size_t>(options.worker_threads, 1);
  options.subscriber_queue_depth = std::max<std::size_t>(options.subscriber_queue_depth, 1);
  return options;
}

}  // namespace

Server::Server(ServerOptions options, RemapStageFactory factory)
    : options_(normalized(std::move(options))),
      start_time_(std::chrono::steady_clock::now()),
      io_(static_cast<int>(options_.worker_threads)),
      writer_(options_.state_directory),
      ingest_(
          bad_input_,
          [this](const std::shared_ptr<const MarkerSample>& sample) { rigs_.dispatch(sample); }),
      control_(ControlContext{io_, rigs_, neutrals_, ingest_, writer_, std::move(factory),
                              RigChannelContext{bad_input_, latencies_}, options_.state_directory,
                              [this] { return stats(); }}),
      strand_(asio::make_strand(io_)),
      signals_(io_, SIGINT, SIGTERM),
      acceptor_(strand_),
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

  metrics_ = std::make_unique<MetricsEndpoint>(io_, tcp::endpoint(address, options_.metrics_port),
                                               [this] { return metrics_text(); });
  metrics_port_ = metrics_->port();

  control_.restore();
  spdlog::info("{}: TCP {}:{}, UDP {}:{}, metrics http://{}:{}/metrics, {} worker thread(s)",
               kServerName, options_.bind_address, tcp_port_, options_.bind_address, udp_port_,
               options_.bind_address, metrics_port_, options_.worker_threads);
}

Server::~Server() { writer_.stop(); }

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
    udp_socket_.close(ignored);
    signals_.cancel(ignored);
    metrics_->stop();
    std::vector<std::shared_ptr<Session>> sessions = live_sessions();
    {
      std::lock_guard lock(sessions_mutex_);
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
          auto session = std::make_shared<Session>(
              std::move(socket),
              SessionContext{ingest_, control_, bad_input_, latencies_, subscriber_queue_drops_,
                             options_.subscriber_queue_depth});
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
  return sessions;
}

std::string Server::metrics_text() const {
  MetricsText m;
  m.family("facerelay_uptime_seconds", "gauge", "Seconds since the daemon started.");
  m.sample("facerelay_uptime_seconds", "",
           std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time_).count());
  ingest_.add_metrics(m);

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
