#pragma once
// facerelayd's HTTP endpoint for Prometheus: `GET /metrics` answers the text exposition
// (format 0.0.4) that a render function returns; any other path is 404, another method
// 405, a request that does not parse (or has a body over 4 KiB, or headers over 8 KiB)
// 400. Boost.Beast on the daemon's io_context, callbacks on strands like the rest of
// server/; at most `kMaxConnections` connections at once, each closed after 10 s without
// a complete request. When all are taken, the oldest connection waiting for a request is
// closed to let the new one in (counted as metrics_evicted), so idle connections cannot
// keep a scrape out; a connection that is answering is never evicted. A failed accept (no
// descriptor left) is retried after a backoff of 10 ms doubling to 1 s.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>

#include "server/bad_input.h"

namespace facerelay::server {

class MetricsEndpoint {
 public:
  static constexpr std::size_t kMaxConnections = 16;

  /// Binds and listens on `endpoint` (port 0: ephemeral). `render` is called on one of
  /// the io_context's threads per scrape and must be thread-safe. `bad_input` (may be
  /// null) counts evictions and accept errors.
  /// \throw boost::system::system_error when the endpoint cannot be bound.
  MetricsEndpoint(boost::asio::io_context& io, const boost::asio::ip::tcp::endpoint& endpoint,
                  std::function<std::string()> render, BadInputCounters* bad_input = nullptr);
  ~MetricsEndpoint();
  MetricsEndpoint(const MetricsEndpoint&) = delete;
  MetricsEndpoint& operator=(const MetricsEndpoint&) = delete;

  std::uint16_t port() const { return port_; }

  /// Starts accepting. Thread-safe.
  void start();
  /// Closes the acceptor and every connection; idempotent, thread-safe.
  void stop();

 private:
  class Session;
  void do_accept();

  boost::asio::io_context& io_;
  boost::asio::strand<boost::asio::io_context::executor_type> strand_;
  boost::asio::ip::tcp::acceptor acceptor_;
  boost::asio::steady_timer accept_timer_;
  std::chrono::milliseconds accept_backoff_{0};  // on strand_
  std::function<std::string()> render_;
  BadInputCounters* bad_input_;
  std::uint16_t port_ = 0;
  bool is_stopping_ = false;  // on strand_

  std::mutex sessions_mutex_;
  std::vector<std::weak_ptr<Session>> sessions_;
};

}  // namespace facerelay::server
