#pragma once
// One connection of the HTTP port (http_endpoint.h): read a request, answer it, again
// while the client keeps it alive; or hand the connection over to a WebSocketSession.
//
// - `GET /metrics`: the Prometheus text exposition (format 0.0.4) of the render function.
// - `GET /ws` with `Upgrade: websocket`: the protocol's WebSocket transport
//   (websocket_session.h), when the Origin is allowed (websocket_origin.h; else 403,
//   counted as origin_refused) and the WebSocket cap has room (else 503, counted as
//   connection_limit). `/ws` without an upgrade is 426.
// - anything else: a file of the viewer directory (static_files.h), or without one a
//   short page at `/` saying the viewer is not installed (other paths 404).
// Only GET and HEAD (else 405); a request that does not parse (or has a body over 4 KiB,
// or headers over 8 KiB) is 400 and closes. 10 s without a complete request closes.

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/parser.hpp>
#include <boost/beast/http/string_body.hpp>

#include "server/bad_input.h"
#include "server/static_files.h"

namespace facerelay::server {

/// What the HTTP port serves.
struct HttpRoutes {
  /// `GET /metrics`'s body; called on one of the io_context's threads, thread-safe.
  std::function<std::string()> metrics;
  /// The viewer's files; null: `/` says the viewer is not installed.
  std::shared_ptr<const StaticFiles> viewer;
  /// Takes over an allowed `/ws` upgrade (moving the stream and the request out) and
  /// returns true, or returns false, touching nothing, when the WebSocket cap is reached.
  /// Empty: no WebSocket transport (`/ws` is 404).
  std::function<bool(boost::beast::tcp_stream& stream,
                     boost::beast::http::request<boost::beast::http::string_body>& request)>
      upgrade;
};

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  /// `socket`'s executor must be a strand of its own; `bad_input` may be null.
  HttpSession(boost::asio::ip::tcp::socket socket, const HttpRoutes& routes,
              BadInputCounters* bad_input);

  void start();
  /// Closes the connection (unless it was handed over). Thread-safe, idempotent.
  void stop();

  /// True while the connection waits for a request (not while it answers one). Thread-safe.
  bool is_waiting() const { return is_waiting_.load(); }
  std::chrono::steady_clock::time_point waiting_since() const {
    return std::chrono::steady_clock::time_point(
        std::chrono::steady_clock::duration(waiting_since_.load()));
  }

 private:
  using Request = boost::beast::http::request<boost::beast::http::string_body>;

  void do_read();
  void on_read(boost::system::error_code ec);
  void upgrade(Request& request);
  void serve_file(const Request& request, std::string_view path);
  template <class Response>
  void respond(Response response, bool keep_alive);
  void respond_text(boost::beast::http::status status, const Request& request, std::string text);
  void count(BadInput reason, const std::string& detail);
  void close();

  boost::asio::any_io_executor executor_;  // the strand, kept past a hand-over
  boost::beast::tcp_stream stream_;
  const HttpRoutes& routes_;
  BadInputCounters* bad_input_;
  boost::beast::flat_buffer buffer_;
  std::optional<boost::beast::http::request_parser<boost::beast::http::string_body>> parser_;
  bool is_closed_ = false;  // also once handed over
  std::atomic<bool> is_waiting_{false};
  std::atomic<std::chrono::steady_clock::rep> waiting_since_{0};
};

}  // namespace facerelay::server
