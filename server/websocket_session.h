#pragma once
// The WebSocket transport of a Session (session.h), after Beast's websocket_session:
// `GET /ws` on the daemon's HTTP port (http_session.h hands over the upgrade request).
// Every binary message is exactly one serialized `Envelope`, without the varint prefix;
// everything else is the protocol of session.h. The session reads each message in
// chunks (so the limits see a message while it arrives, like TCP's), refuses:
// - a text message (websocket_text), at its first frame,
// - a message over max_message_size that is no allowed upload (message_too_large),
// - a binary message that is no Envelope (malformed_envelope),
// each counted and closing the connection. The daemon's vertex and marker frames are
// written as they are queued, the varint prefix of their shared bytes skipped (no copy).
// The opening handshake must complete within the handshake timeout; Beast's own idle
// timeout is off (the session's timeouts apply), and closing is abrupt (no close frame).

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <boost/beast/websocket/stream.hpp>

#include "server/session.h"

namespace facerelay::server {

class WebSocketSession final : public Session {
 public:
  using UpgradeRequest = boost::beast::http::request<boost::beast::http::string_body>;

  /// `stream`'s executor must be a strand of its own; `upgrade` is the HTTP request that
  /// asked for the upgrade (its Origin already checked).
  WebSocketSession(boost::beast::tcp_stream stream, UpgradeRequest upgrade, SessionContext context);

 private:
  void begin() override;
  void write(const std::vector<std::shared_ptr<const std::string>>& messages) override;
  void close_transport() override;
  /// 0 once closed: a message_ that a pending read still writes into is freed later.
  std::size_t partial_message_bytes() const override { return is_stopped() ? 0 : message_.size(); }
  boost::asio::ip::tcp::endpoint remote_endpoint(boost::system::error_code& ec) const override;
  const char* kind() const override { return "websocket"; }

  std::shared_ptr<WebSocketSession> self() {
    return std::static_pointer_cast<WebSocketSession>(shared_from_this());
  }
  void do_read();
  void on_read(boost::system::error_code ec, std::size_t n);
  void write_next();

  boost::beast::websocket::stream<boost::beast::tcp_stream> ws_;
  UpgradeRequest upgrade_;
  bool is_open_ = false;  // the handshake completed

  // Only on the strand.
  boost::beast::flat_buffer message_;  // the message being read
  bool is_read_pending_ = false;       // an async_read_some into message_ is running
  bool is_message_checked_ = false;    // its size was allowed (an upload) or refused
  const std::vector<std::shared_ptr<const std::string>>* writing_ = nullptr;
  std::size_t next_write_ = 0;
};

}  // namespace facerelay::server
