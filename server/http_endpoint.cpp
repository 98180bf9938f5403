#include "server/http_endpoint.h"

#include <algorithm>
#include <string>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/post.hpp>

namespace facerelay::server {

namespace asio = boost::asio;
using boost::asio::ip::tcp;
using boost::system::error_code;

HttpEndpoint::HttpEndpoint(asio::io_context& io, const tcp::endpoint& endpoint, HttpRoutes routes,
                           BadInputCounters* bad_input)
    : io_(io),
      strand_(asio::make_strand(io)),
      acceptor_(strand_),
      accept_timer_(strand_),
      routes_(std::move(routes)),
      bad_input_(bad_input) {
  acceptor_.open(endpoint.protocol());
  acceptor_.set_option(tcp::acceptor::reuse_address(true));
  acceptor_.bind(endpoint);
  acceptor_.listen();
  port_ = acceptor_.local_endpoint().port();
}

HttpEndpoint::~HttpEndpoint() = default;

void HttpEndpoint::start() {
  asio::post(strand_, [this] {
    if (!is_stopping_) do_accept();
  });
}

void HttpEndpoint::stop() {
  asio::post(strand_, [this] {
    if (is_stopping_) return;
    is_stopping_ = true;
    error_code ignored;
    acceptor_.close(ignored);
    accept_timer_.cancel();
    std::vector<std::shared_ptr<HttpSession>> sessions;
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

void HttpEndpoint::do_accept() {
  acceptor_.async_accept(
      asio::make_strand(io_),
      asio::bind_executor(strand_, [this](error_code ec, tcp::socket socket) {
        if (ec == asio::error::operation_aborted || is_stopping_) return;
        if (ec) {
          accept_backoff_ = std::clamp(2 * accept_backoff_, std::chrono::milliseconds(10),
                                       std::chrono::milliseconds(1000));
          const std::string detail = "http: accept: " + ec.message() + "; retrying in " +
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
        std::shared_ptr<HttpSession> evicted;
        bool is_full = false;
        auto session = std::make_shared<HttpSession>(std::move(socket), routes_, bad_input_);
        {
          std::lock_guard lock(sessions_mutex_);
          std::erase_if(sessions_, [](const std::weak_ptr<HttpSession>& s) { return s.expired(); });
          if (sessions_.size() >= kMaxConnections) {
            // The oldest connection waiting for a request makes room.
            auto oldest = sessions_.end();
            std::shared_ptr<HttpSession> candidate;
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
                               "http: " + std::to_string(kMaxConnections) +
                                   " connections open, the oldest idle one closed");
          }
        }
        if (is_full) {
          spdlog::warn("http: {} connections open and answering, refusing another",
                       kMaxConnections);
          session.reset();  // closes the socket
        } else {
          session->start();
        }
        do_accept();
      }));
}

}  // namespace facerelay::server
