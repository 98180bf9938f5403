#pragma once
// The TCP transport of a Session (session.h): `Envelope`s each prefixed by its length as
// a base-128 varint (proto/wire/framing.h), decoded as the bytes arrive, written in one
// gathered write. TCP_NODELAY is set: a frame's last segment must not wait for the peer's
// delayed acknowledgement. A length prefix over the limits closes the connection as soon
// as it (and the first bytes that tell an upload) arrived, before the message is buffered.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <boost/asio/buffer.hpp>
#include <boost/asio/ip/tcp.hpp>

#include "proto/wire/framing.h"
#include "server/session.h"

namespace facerelay::server {

class TcpSession final : public Session {
 public:
  /// `socket`'s executor must be a strand of its own.
  TcpSession(boost::asio::ip::tcp::socket socket, SessionContext context);

 private:
  void begin() override;
  void write(const std::vector<std::shared_ptr<const std::string>>& messages) override;
  void close_transport() override;
  std::size_t partial_message_bytes() const override { return decoder_.buffered_size(); }
  boost::asio::ip::tcp::endpoint remote_endpoint(boost::system::error_code& ec) const override {
    return socket_.remote_endpoint(ec);
  }
  const char* kind() const override { return "session"; }

  std::shared_ptr<TcpSession> self() {
    return std::static_pointer_cast<TcpSession>(shared_from_this());
  }
  void do_read();
  void on_read(boost::system::error_code ec, std::size_t n);
  // Tracks the first bytes of the partial message after a read of `chunk`.
  void remember_head(std::string_view chunk, std::uint64_t chunk_start);
  // False when the message is refused (the connection closing).
  bool allows(std::uint64_t length, std::string_view head, bool is_whole);

  boost::asio::ip::tcp::socket socket_;  // its executor is this session's strand
  std::vector<char> read_buffer_;
  wire::DelimitedDecoder decoder_;
  std::vector<boost::asio::const_buffer> buffers_;

  // Only on the strand.
  std::uint64_t stream_in_ = 0;   // bytes read
  std::uint64_t stream_out_ = 0;  // bytes of the whole messages decoded
  std::uint64_t head_start_ = 0;  // the stream offset of head_
  std::string head_;              // the partial message's first bytes (its length prefix on)
  bool is_head_allowed_ = false;  // the partial message was checked against the limits
};

}  // namespace facerelay::server
