#include "clients/lib/envelope_stream.h"

#include <poll.h>
#include <sys/socket.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include <boost/asio/error.hpp>
#include <boost/asio/ip/address.hpp>

#include "clients/lib/errors.h"

namespace facerelay::client {

namespace {

namespace asio = boost::asio;
using boost::asio::ip::tcp;
using Clock = std::chrono::steady_clock;

int milliseconds_left(Clock::time_point deadline) {
  const auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - Clock::now());
  return static_cast<int>(std::clamp<std::chrono::milliseconds::rep>(left.count(), 0, 1 << 30));
}

bool is_would_block(const boost::system::error_code& ec) {
  return ec == asio::error::would_block || ec == asio::error::try_again;
}

}  // namespace

std::string peer_name(const ConnectOptions& options) {
  return options.host + ":" + std::to_string(options.port);
}

std::pair<std::string, std::uint16_t> parse_host_port(const std::string& text, bool allow_zero) {
  const std::size_t colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == text.size()) {
    throw std::invalid_argument("'" + text + "' is not HOST:PORT");
  }
  std::string host = text.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']')
    host = host.substr(1, host.size() - 2);
  unsigned port = 0;
  const char* begin = text.data() + colon + 1;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(begin, end, port);
  if (ec != std::errc() || ptr != end || port > 65535 || (port == 0 && !allow_zero)) {
    throw std::invalid_argument("'" + text + "': the port must be a number in " +
                                (allow_zero ? "0" : "1") + "..65535");
  }
  return {host, static_cast<std::uint16_t>(port)};
}

EnvelopeStream::EnvelopeStream(const ConnectOptions& options)
    : options_(options), peer_(peer_name(options)), socket_(io_), read_buffer_(256 * 1024) {
  const Clock::time_point deadline = Clock::now() + options_.timeout;
  boost::system::error_code ec;
  tcp::resolver resolver(io_);
  const tcp::resolver::results_type endpoints =
      resolver.resolve(options_.host, std::to_string(options_.port), ec);
  if (ec || endpoints.empty()) {
    throw ConnectionError("EnvelopeStream: cannot resolve '" + options_.host +
                          "': " + ec.message());
  }
  std::string failures;
  bool is_connected = false;
  for (const auto& entry : endpoints) {
    const tcp::endpoint endpoint = entry.endpoint();
    socket_.close(ec);
    socket_.open(endpoint.protocol(), ec);
    if (ec) {
      failures += " " + ec.message();
      continue;
    }
    if (options_.receive_buffer_bytes > 0) {
      socket_.set_option(asio::socket_base::receive_buffer_size(options_.receive_buffer_bytes), ec);
    }
    socket_.non_blocking(true, ec);
    socket_.connect(endpoint, ec);
    if (ec == asio::error::in_progress || is_would_block(ec)) {
      if (!wait(POLLOUT, deadline)) {
        throw TimeoutError("EnvelopeStream: connecting to " + peer_ + " took longer than " +
                           std::to_string(options_.timeout.count()) + " ms");
      }
      int error = 0;
      socklen_t size = sizeof error;
      if (::getsockopt(socket_.native_handle(), SOL_SOCKET, SO_ERROR, &error, &size) != 0)
        error = errno;
      ec = error == 0 ? boost::system::error_code()
                      : boost::system::error_code(error, boost::system::system_category());
    }
    if (!ec) {
      is_connected = true;
      break;
    }
    failures += " " + ec.message();
  }
  if (!is_connected)
    throw ConnectionError("EnvelopeStream: cannot connect to " + peer_ + ":" + failures);
  socket_.set_option(tcp::no_delay(true), ec);

  v1::Envelope hello;
  hello.mutable_hello()->set_protocol_version(wire::kProtocolVersion);
  hello.mutable_hello()->set_client_name(options_.client_name);
  hello.mutable_hello()->set_control_token(options_.control_token);
  send(hello);
  v1::Envelope answer;
  if (!receive(answer, std::chrono::milliseconds(milliseconds_left(deadline)))) {
    throw TimeoutError("EnvelopeStream: no Welcome from " + peer_ + " within " +
                       std::to_string(options_.timeout.count()) + " ms");
  }
  if (answer.has_reply()) {  // the daemon refused the Hello (protocol version, token)
    throw ProtocolError("EnvelopeStream: " + peer_ +
                        " refused the connection: " + answer.reply().message());
  }
  if (!answer.has_welcome()) {
    throw ProtocolError("EnvelopeStream: " + peer_ + " answered Hello with envelope content " +
                        std::to_string(answer.content_case()) + ", not a Welcome");
  }
  welcome_ = answer.welcome();
}

std::string read_control_token(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in) throw ClientError("read_control_token: cannot read '" + file.string() + "'");
  const std::string all = text.str();
  const std::size_t first = all.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) {
    throw ClientError("read_control_token: '" + file.string() + "' holds no token");
  }
  return all.substr(first, all.find_last_not_of(" \t\r\n") - first + 1);
}

EnvelopeStream::~EnvelopeStream() {
  boost::system::error_code ec;
  socket_.shutdown(tcp::socket::shutdown_both, ec);
  socket_.close(ec);
}

bool EnvelopeStream::wait(short events, Clock::time_point deadline) {
  for (;;) {
    pollfd fd{socket_.native_handle(), events, 0};
    const int n = ::poll(&fd, 1, milliseconds_left(deadline));
    if (n > 0) return true;
    if (n == 0) return false;
    if (errno != EINTR) {
      throw ConnectionError("EnvelopeStream: poll on the connection to " + peer_ +
                            " failed: " + std::strerror(errno));
    }
  }
}

void EnvelopeStream::send(const v1::Envelope& envelope) {
  write_buffer_.clear();
  wire::append_delimited(envelope, write_buffer_);
  send_bytes(write_buffer_);
}

void EnvelopeStream::send_bytes(std::string_view bytes) {
  const Clock::time_point deadline = Clock::now() + options_.timeout;
  while (!bytes.empty()) {
    boost::system::error_code ec;
    const std::size_t n = socket_.write_some(asio::buffer(bytes.data(), bytes.size()), ec);
    if (!ec) {
      bytes.remove_prefix(n);
      continue;
    }
    if (!is_would_block(ec)) {
      throw ConnectionError("EnvelopeStream: writing to " + peer_ + " failed: " + ec.message());
    }
    if (!wait(POLLOUT, deadline)) {
      throw TimeoutError("EnvelopeStream: " + peer_ + " took no bytes for " +
                         std::to_string(options_.timeout.count()) + " ms (" +
                         std::to_string(bytes.size()) + " bytes left)");
    }
  }
}

bool EnvelopeStream::receive(v1::Envelope& out, std::chrono::milliseconds timeout) {
  const Clock::time_point deadline = Clock::now() + timeout;
  for (;;) {
    const wire::DecodeResult result = decoder_.next();
    if (result.status == wire::DecodeStatus::kMessage) {
      if (!out.ParseFromArray(result.message.data(), static_cast<int>(result.message.size()))) {
        throw ProtocolError("EnvelopeStream: " + peer_ + " sent a " +
                            std::to_string(result.message.size()) +
                            "-byte message that is not an Envelope");
      }
      return true;
    }
    if (result.status == wire::DecodeStatus::kFailed) {
      throw ProtocolError("EnvelopeStream: the stream from " + peer_ +
                          " broke: " + decoder_.error());
    }
    boost::system::error_code ec;
    const std::size_t n = socket_.read_some(asio::buffer(read_buffer_), ec);
    if (!ec) {
      decoder_.append(std::string_view(read_buffer_.data(), n));
      continue;
    }
    if (ec == asio::error::eof) {
      throw ConnectionError("EnvelopeStream: " + peer_ + " closed the connection");
    }
    if (!is_would_block(ec)) {
      throw ConnectionError("EnvelopeStream: reading from " + peer_ + " failed: " + ec.message());
    }
    if (!wait(POLLIN, deadline)) return false;
  }
}

}  // namespace facerelay::client
