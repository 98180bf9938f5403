#include "server/http_session.h"

#include <utility>

#include <boost/asio/post.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket/rfc6455.hpp>

#include "server/websocket_origin.h"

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
constexpr char kMetricsType[] = "text/plain; version=0.0.4; charset=utf-8";

constexpr char kNoViewerPage[] =
    "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>facerelayd</title></head>\n"
    "<body><h1>facerelayd</h1>\n<p>The viewer is not installed: build it (clients/viewer, "
    "<code>npm ci &amp;&amp; npm run build</code>) and start facerelayd with "
    "<code>--viewer-directory clients/viewer/dist</code>.</p>\n"
    "<p><a href=\"/metrics\">/metrics</a></p></body></html>\n";

}  // namespace

HttpSession::HttpSession(tcp::socket socket, const HttpRoutes& routes, BadInputCounters* bad_input)
    : executor_(socket.get_executor()),
      stream_(std::move(socket)),
      routes_(routes),
      bad_input_(bad_input) {}

void HttpSession::start() {
  asio::post(executor_, [self = shared_from_this()] { self->do_read(); });
}

void HttpSession::stop() {
  asio::post(executor_, [self = shared_from_this()] { self->close(); });
}

void HttpSession::count(BadInput reason, const std::string& detail) {
  if (bad_input_) bad_input_->report(reason, detail);
}

void HttpSession::do_read() {
  if (is_closed_) return;
  parser_.emplace();
  parser_->body_limit(kBodyLimit);
  parser_->header_limit(kHeaderLimit);
  stream_.expires_after(kIdleTimeout);
  waiting_since_.store(std::chrono::steady_clock::now().time_since_epoch().count());
  is_waiting_.store(true);
  http::async_read(stream_, buffer_, *parser_,
                   [self = shared_from_this()](error_code ec, std::size_t) { self->on_read(ec); });
}

void HttpSession::on_read(error_code ec) {
  is_waiting_.store(false);
  if (is_closed_) return;
  if (ec == http::error::end_of_stream || ec == beast::error::timeout ||
      ec == asio::error::operation_aborted || ec == asio::error::connection_reset) {
    return close();
  }
  if (ec) {  // the request does not parse: answer 400 and close
    http::response<http::string_body> response(http::status::bad_request, 11);
    response.set(http::field::content_type, "text/plain; charset=utf-8");
    response.body() = "bad request: " + ec.message() + "\n";
    response.prepare_payload();
    return respond(std::move(response), false);
  }
  Request& request = parser_->get();
  const std::string_view target(request.target().data(), request.target().size());
  const std::string_view path = target.substr(0, target.find_first_of("?#"));
  if (request.method() != http::verb::get && request.method() != http::verb::head) {
    http::response<http::string_body> response(http::status::method_not_allowed, request.version());
    response.set(http::field::content_type, "text/plain; charset=utf-8");
    response.set(http::field::allow, "GET, HEAD");
    response.body() = "only GET and HEAD are served\n";
    response.prepare_payload();
    return respond(std::move(response), request.keep_alive());
  }
  if (path == "/ws" && routes_.upgrade) {
    if (!beast::websocket::is_upgrade(request)) {
      return respond_text(http::status::upgrade_required, request,
                          "/ws is the protocol's WebSocket transport: send a WebSocket upgrade");
    }
    return upgrade(request);
  }
  if (path == "/metrics") {
    http::response<http::string_body> response(http::status::ok, request.version());
    response.set(http::field::content_type, kMetricsType);
    response.body() = routes_.metrics ? routes_.metrics() : std::string();
    response.prepare_payload();
    if (request.method() == http::verb::head) response.body().clear();
    return respond(std::move(response), request.keep_alive());
  }
  if (!routes_.viewer) {
    if (path != "/") {
      return respond_text(http::status::not_found, request,
                          "not found: the viewer is not installed; /metrics and /ws are served");
    }
    http::response<http::string_body> response(http::status::ok, request.version());
    response.set(http::field::content_type, "text/html; charset=utf-8");
    response.body() = kNoViewerPage;
    response.prepare_payload();
    if (request.method() == http::verb::head) response.body().clear();
    return respond(std::move(response), request.keep_alive());
  }
  serve_file(request, path);
}

void HttpSession::upgrade(Request& request) {
  const std::string_view origin(request[http::field::origin].data(),
                                request[http::field::origin].size());
  const std::string_view host(request[http::field::host].data(), request[http::field::host].size());
  if (!is_allowed_origin(origin, host)) {
    count(BadInput::kOriginRefused, "http: a WebSocket upgrade from origin '" +
                                        std::string(origin.substr(0, 200)) + "' for host '" +
                                        std::string(host.substr(0, 200)) + "' refused");
    return respond_text(http::status::forbidden, request,
                        "the WebSocket transport serves pages of this daemon's own origin only");
  }
  if (routes_.upgrade(stream_, request)) {
    is_closed_ = true;  // the stream belongs to the WebSocket session now
    return;
  }
  respond_text(http::status::service_unavailable, request,
               "too many WebSocket connections are open; try again later");
}

void HttpSession::serve_file(const Request& request, std::string_view path) {
  const StaticLookup found = routes_.viewer->find(path);
  switch (found.status) {
    case StaticStatus::kOk:
      break;
    case StaticStatus::kNotFound:
      return respond_text(http::status::not_found, request, "not found: " + found.reason);
    case StaticStatus::kRefused:
      count(BadInput::kViewerPathRefused, "http: viewer path refused: " + found.reason);
      return respond_text(http::status::not_found, request, "not found: " + found.reason);
  }
  http::file_body::value_type body;
  error_code ec;
  body.open(found.path.c_str(), beast::file_mode::scan, ec);
  if (ec) return respond_text(http::status::not_found, request, "not found: cannot be read");
  const std::uint64_t size = body.size();
  if (size > StaticFiles::kMaxFileSize) {
    count(BadInput::kViewerPathRefused, "http: a viewer file of " + std::to_string(size) +
                                            " bytes, over " +
                                            std::to_string(StaticFiles::kMaxFileSize));
    return respond_text(http::status::forbidden, request, "the file is too large to serve");
  }
  const auto set_headers = [&](auto& response) {
    response.set(http::field::content_type, std::string(found.content_type));
    response.set("X-Content-Type-Options", "nosniff");
    response.set(http::field::cache_control, "no-cache");
  };
  if (request.method() == http::verb::head) {
    http::response<http::empty_body> response(http::status::ok, request.version());
    set_headers(response);
    response.content_length(size);
    return respond(std::move(response), request.keep_alive());
  }
  http::response<http::file_body> response(std::piecewise_construct,
                                           std::make_tuple(std::move(body)),
                                           std::make_tuple(http::status::ok, request.version()));
  set_headers(response);
  response.content_length(size);
  respond(std::move(response), request.keep_alive());
}

void HttpSession::respond_text(http::status status, const Request& request, std::string text) {
  http::response<http::string_body> response(status, request.version());
  response.set(http::field::content_type, "text/plain; charset=utf-8");
  response.body() = std::move(text) + "\n";
  response.prepare_payload();
  if (request.method() == http::verb::head) response.body().clear();
  respond(std::move(response), request.keep_alive());
}

template <class Response>
void HttpSession::respond(Response response, bool keep_alive) {
  response.keep_alive(keep_alive);
  auto shared = std::make_shared<Response>(std::move(response));
  stream_.expires_after(kIdleTimeout);
  http::async_write(stream_, *shared,
                    [self = shared_from_this(), shared, keep_alive](error_code ec, std::size_t) {
                      if (ec || !keep_alive) return self->close();
                      self->do_read();
                    });
}

void HttpSession::close() {
  if (is_closed_) return;
  is_closed_ = true;
  error_code ignored;
  stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
  stream_.close();
}

}  // namespace facerelay::server
