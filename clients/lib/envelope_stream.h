#pragma once
// One TCP connection to facerelayd carrying length-delimited `Envelope`s (see
// proto/facerelay.proto), with a timeout on every blocking step: connect, the Hello /
// Welcome handshake, every write and every read.
//
// The socket is non-blocking underneath; waiting is poll(2) with the time left to a
// deadline, so no call blocks longer than it was told, and no thread is needed.

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/framing.h"

namespace facerelay::client {

/// Where and how to connect.
struct ConnectOptions {
  /// Host name or address of the daemon. Default 127.0.0.1.
  std::string host = "127.0.0.1";
  /// The daemon's TCP port (control, TCP ingest and subscribers). Default 7401.
  std::uint16_t port = 7401;
  /// Sent in `Hello.client_name`; the daemon's logs and stats name the client by it.
  std::string client_name = "facerelay-client";
  /// Bound on connecting, on the Welcome, on each write and on each reply. Default 5 s.
  std::chrono::milliseconds timeout = std::chrono::seconds(5);
  /// SO_RCVBUF in bytes; 0 keeps the system's default. A small value makes a client that
  /// stops reading back up quickly (tests of stalled subscribers).
  int receive_buffer_bytes = 0;
  /// Sent in `Hello.control_token`: a daemon started with `--control-token-file` serves
  /// requests (subscribe included) only on a connection that carries its token, and
  /// refuses a wrong one; empty sends none (a daemon without a token serves loopback
  /// peers only). See read_control_token. Default: empty.
  std::string control_token;
};

/// The control token in `file`, as facerelayd reads its --control-token-file: the file's
/// text without leading and trailing white space.
/// \throw ClientError naming the file when it cannot be read or holds no token.
std::string read_control_token(const std::filesystem::path& file);

/// "host:port" of `options`, for messages.
std::string peer_name(const ConnectOptions& options);

/// Splits "HOST:PORT" (or "[V6]:PORT").
/// \throw std::invalid_argument naming `text` when there is no colon or the port is not
///        a number in 1..65535 (0 too when `allow_zero`).
std::pair<std::string, std::uint16_t> parse_host_port(const std::string& text,
                                                      bool allow_zero = false);

/// A connected, greeted Envelope stream.
class EnvelopeStream {
 public:
  /// Connects to `options.host:options.port`, sends `Hello` (protocol version
  /// wire::kProtocolVersion, `options.client_name`, `options.control_token`) and waits
  /// for the `Welcome`.
  /// \throw ConnectionError when the host does not resolve, the connection is refused or
  ///        closed before the Welcome.
  /// \throw TimeoutError when connecting or the Welcome takes longer than options.timeout.
  /// \throw ProtocolError when the first message is not a Welcome (a daemon that does not
  ///        speak the protocol version, or whose control token differs from a non-empty
  ///        `options.control_token`, refuses with a Reply, whose message is passed on).
  explicit EnvelopeStream(const ConnectOptions& options);
  ~EnvelopeStream();
  EnvelopeStream(const EnvelopeStream&) = delete;
  EnvelopeStream& operator=(const EnvelopeStream&) = delete;

  /// Writes `envelope`, length-delimited, within options.timeout.
  /// \throw TimeoutError when the peer does not take the bytes in time (it stopped
  ///        reading); the stream is then unusable, as part of a message may be sent.
  /// \throw ConnectionError when the connection failed.
  void send(const v1::Envelope& envelope);

  /// Writes raw bytes (framing included, or deliberately broken, for tests).
  /// \throw as send().
  void send_bytes(std::string_view bytes);

  /// Reads the next envelope into `out`, waiting at most `timeout`.
  /// \return false when none arrived in time (`out` is then unspecified).
  /// \throw ConnectionError when the peer closed the connection or it failed.
  /// \throw ProtocolError when the framing broke or a message is not an Envelope.
  bool receive(v1::Envelope& out, std::chrono::milliseconds timeout);

  /// The daemon's Welcome. Its `max_message_size` is the largest envelope this connection
  /// may send: 1 MiB by default (the daemon's --max-message-size), or its
  /// --max-upload-size (64 MiB by default) for a register_rig upload on a connection that
  /// may send requests; a longer one makes the daemon close the connection.
  const v1::Welcome& welcome() const { return welcome_; }
  const ConnectOptions& options() const { return options_; }
  /// "host:port", for messages.
  const std::string& peer() const { return peer_; }

 private:
  // Waits until the socket is readable (POLLIN) or writable (POLLOUT) before `deadline`;
  // false on timeout.
  bool wait(short events, std::chrono::steady_clock::time_point deadline);

  ConnectOptions options_;
  std::string peer_;
  boost::asio::io_context io_;
  boost::asio::ip::tcp::socket socket_;
  wire::DelimitedDecoder decoder_;
  std::vector<char> read_buffer_;
  std::string write_buffer_;
  v1::Welcome welcome_;
};

}  // namespace facerelay::client
