#pragma once
// facerelayd's HTTP port: the listener of `GET /metrics` (Prometheus), the viewer's files
// and the protocol's WebSocket transport `GET /ws` (http_session.h says what each path
// serves). Boost.Beast on the daemon's io_context, callbacks on strands like the rest of
// server/; at most `kMaxConnections` HTTP connections at once, each closed after 10 s
// without a complete request. When all are taken, the oldest connection waiting for a
// request is closed to let the new one in (counted as metrics_evicted), so idle
// connections cannot keep a scrape out; a connection that is answering is never evicted.
// A connection upgraded to a WebSocket leaves this count for the WebSocket cap
// (ServerOptions::max_websocket_connections), so viewers cannot keep a scrape out either.
// A failed accept (no descriptor left) is retried after a backoff of 10 ms doubling to 1 s.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>

#include "server/bad_input.h"
#include "server/http_session.h"

namespace facerelay::server {

class HttpEndpoint {
 public:
  static constexpr std::size_t kMaxConnections = 16;

  /// Binds and listens on `endpoint` (port 0: ephemeral). `bad_input` (may be null)
  /// counts evictions, accept errors and refusals.
  /// \throw boost::system::system_error when the endpoint cannot be bound.
  HttpEndpoint(boost::asio::io_context& io, const boost::asio::ip::tcp::endpoint& endpoint,
               HttpRoutes routes, BadInputCounters* bad_input = nullptr);
  ~HttpEndpoint();
  HttpEndpoint(const HttpEndpoint&) = delete;
  HttpEndpoint& operator=(const HttpEndpoint&) = delete;

  std::uint16_t port() const { return port_; }

  /// Starts accepting. Thread-safe.
  void start();
  /// Closes the acceptor and every HTTP connection (not the WebSocket sessions, which
  /// the daemon owns); idempotent, thread-safe.
  void stop();

 private:
  void do_accept();

  boost::asio::io_context& io_;
  boost::asio::strand<boost::asio::io_context::executor_type> strand_;
  boost::asio::ip::tcp::acceptor acceptor_;
  boost::asio::steady_timer accept_timer_;
  std::chrono::milliseconds accept_backoff_{0};  // on strand_
  const HttpRoutes routes_;                      // outlives every HttpSession (stop first)
  BadInputCounters* bad_input_;
  std::uint16_t port_ = 0;
  bool is_stopping_ = false;  // on strand_

  std::mutex sessions_mutex_;
  std::vector<std::weak_ptr<HttpSession>> sessions_;
};

}  // namespace facerelay::server
