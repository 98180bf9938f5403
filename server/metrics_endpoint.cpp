#include "server/metrics_endpoint.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <optional>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/post.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

namespace facerelay::server {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = boost::beast::http;
using boost::asio::ip::tcp;
using boost::system::error_code;

namespace {

constexpr std::size_t kBodyLimit = 4 * 1024;
constexpr std::uint32_t kHeaderLimit = 8 * 1024;
constexpr auto kIdleTimeout = std::chrono::seconds(10);
constexpr char kContentType[] = "text/plain; version=0.0.4; charset=utf-8";

}  // namespace

// One HTTP connection: read a request, answer it, again while the client keeps it alive.
class MetricsEndpoint::Session : public std::enable_shared_from_this<Session> {
 public:
  Session(tcp::socket socket, std::function<std::string()> render)
      : stream_(std::move(socket)), render_(std::move(render)) {}

  void start() {
    asio::post(stream_.get_executor(), [self = shared_from_this()] { self->do_read(); });
  }

  void stop() {
    asio::post(stream_.get_executor(), [self = shared_from_this()] { self->close(); });
  }

  /// True while the connection waits for a request (not while it answers one). Thread-safe.
  bool is_waiting() const { return is_waiting_.load(); }
  std::chrono::steady_clock::time_point waiting_since() const {
    return std::chrono::steady_clock::time_point(
        std::chrono::steady_clock::duration(waiting_since_.load()));
  }

 private:
  void do_read() {
    if (is_closed_) return;
    parser_.emplace();
    parser_->body_limit(kBodyLimit);
    parser_->header_limit(kHeaderLimit);
    stream_.expires_after(kIdleTimeout);
    waiting_since_.store(std::chrono::steady_clock::now().time_since_epoch().count());
    is_waiting_.store(true);
    http::async_read(
        stream_, buffer_, *parser_,
        [self = shared_from_this()](error_code ec, std::size_t) { self->on_read(ec); });
  }

  void on_read(error_code ec) {
    is_waiting_.store(false);
    if (ec == http::error::end_of_stream || ec == beast::error::timeout ||
        ec == asio::error::operation_aborted || ec == asio::error::connection_reset) {
      return close();
    }
    if (ec) {  // the request does not parse: answer 400 and close
      return respond(error_response(http::status::bad_request, 11, "bad request: " + ec.message()),
                     false);
    }
    const http::request<http::string_body>& request = parser_->get();
    const bool keep_alive = request.keep_alive();
    const std::string_view target(request.target().data(), request.target().size());
    const std::string_view path = target.substr(0, target.find('?'));
    if (request.method() != http::verb::get && request.method() != http::verb::head) {
      auto response = error_response(http::status::method_not_allowed, request.version(),
                                     "only GET /metrics is served");
      response.set(http::field::allow, "GET, HEAD");
      return respond(std::move(response), keep_alive);
    }
    if (path != "/metrics") {
      return respond(error_response(http::status::not_found, request.version(),
                                    "not found: only /metrics is served"),
                     keep_alive);
    }
    http::response<http::string_body> response(http::status::ok, request.version());
    response.set(http::field::content_type, kContentType);
    response.body() = render_();
    response.prepare_payload();
    if (request.method() == http::verb::head) response.body().clear();
    respond(std::move(response), keep_alive);
  }

  static http::response<http::string_body> error_response(http::status status, unsigned version,
                                                          std::string text) {
    http::response<http::string_body> response(status, version);
    response.set(http::field::content_type, "text/plain; charset=utf-8");
    response.body() = std::move(text) + "\n";
    response.prepare_payload();
    return response;
  }

  void respond(http::response<http::string_body> response, bool keep_alive) {
    response.keep_alive(keep_alive);
    auto shared = std::make_shared<http::response<http::string_body>>(std::move(response));
    stream_.expires_after(kIdleTimeout);
    http::async_write(stream_, *shared,
                      [self = shared_from_this(), shared, keep_alive](error_code ec, std::size_t) {
                        if (ec || !keep_alive) return self->close();
                        self->do_read();
                      });
  }

  void close() {
    if (is_closed_) return;
    is_closed_ = true;
    error_code ignored;
    stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
    stream_.close();
  }

  beast::tcp_stream stream_;  // its executor is this connection's strand
  const std::function<std::string()> render_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  bool is_closed_ = false;
  std::atomic<bool> is_waiting_{false};
  std::atomic<std::chrono::steady_clock::rep> waiting_since_{0};
};

MetricsEndpoint::MetricsEndpoint(asio::io_context& io, const tcp::endpoint& endpoint,
                                 std::function<std::string()> render, BadInputCounters* bad_input)
    : io_(io),
      strand_(asio::make_strand(io)),
      acceptor_(strand_),
      accept_timer_(strand_),
      render_(std::move(render)),
      bad_input_(bad_input) {
  acceptor_.open(endpoint.protocol());
  acceptor_.set_option(tcp::acceptor::reuse_address(true));
  acceptor_.bind(endpoint);
  acceptor_.listen();
  port_ = acceptor_.local_endpoint().port();
}

MetricsEndpoint::~MetricsEndpoint() = default;

void MetricsEndpoint::start() {
  asio::post(strand_, [this] {
    if (!is_stopping_) do_accept();
  });
}

void MetricsEndpoint::stop() {
  asio::post(strand_, [this] {
    if (is_stopping_) return;
    is_stopping_ = true;
    error_code ignored;
    acceptor_.close(ignored);
    accept_timer_.cancel();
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

void MetricsEndpoint::do_accept() {
  acceptor_.async_accept(
      asio::make_strand(io_),
      asio::bind_executor(strand_, [this](error_code ec, tcp::socket socket) {
        if (ec == asio::error::operation_aborted || is_stopping_) return;
        if (ec) {
          accept_backoff_ = std::clamp(2 * accept_backoff_, std::chrono::milliseconds(10),
                                       std::chrono::milliseconds(1000));
          const std::string detail = "metrics: accept: " + ec.message() + "; retrying in " +
                                     std::to_string(accept_backoff_.count()) + " ms";
          if (bad_input_) {
            bad_input_->report(BadInput::kAcceptError, detail);
          }
          accept_timer_.expires_after(accept_backoff_);
          accept_timer_.async_wait([this](error_code timer_error) {
            if (!timer_error && !is_stopping_) do_accept();
          });
          return;
        }
        accept_backoff_ = std::chrono::milliseconds(0);
        std::shared_ptr<Session> evicted;
        bool is_full = false;
        auto session = std::make_shared<Session>(std::move(socket), render_);
        {
          std::lock_guard lock(sessions_mutex_);
          std::erase_if(sessions_, [](const std::weak_ptr<Session>& s) { return s.expired(); });
          if (sessions_.size() >= kMaxConnections) {
            // The oldest connection waiting for a request makes room.
            auto oldest = sessions_.end();
            std::shared_ptr<Session> candidate;
            for (auto it = sessions_.begin(); it != sessions_.end(); ++it) {
              auto live = it->lock();
              if (!live || !live->is_waiting()) continue;
              if (!candidate || live->waiting_since() < candidate->waiting_since()) {
                candidate = std::move(live);
                oldest = it;
              }
            }
            if (candidate) {
              evicted = std::move(candidate);
              sessions_.erase(oldest);
            } else {
              is_full = true;
            }
          }
          if (!is_full) sessions_.push_back(session);
        }
        if (evicted) {
          evicted->stop();
          if (bad_input_) {
            bad_input_->report(BadInput::kMetricsEvicted,
                               "metrics: " + std::to_string(kMaxConnections) +
                                   " connections open, the oldest idle one closed");
          }
        }
        if (is_full) {
          spdlog::warn("metrics: {} connections open and answering, refusing another",
                       kMaxConnections);
          session.reset();  // closes the socket
        } else {
          session->start();
        }
        do_accept();
      }));
}

}  // namespace facerelay::server
