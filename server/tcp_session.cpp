#include "server/tcp_session.h"

#include <algorithm>
#include <optional>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/write.hpp>

#include "server/upload_prefix.h"

namespace facerelay::server {

namespace asio = boost::asio;
using boost::asio::ip::tcp;
using boost::system::error_code;

namespace {

// Bytes of a partial message kept to check it against the limits: its length prefix
// and the first bytes an upload is recognised by.
constexpr std::size_t kHeadSize = wire::kMaxVarint32Size + kUploadPrefixSize;

// The length prefix of `head`, or nullopt while it is incomplete.
std::optional<std::pair<std::uint64_t, std::size_t>> length_prefix(std::string_view head) {
  std::uint64_t length = 0;
  for (std::size_t i = 0; i < head.size() && i < wire::kMaxVarint32Size; ++i) {
    const auto byte = static_cast<unsigned char>(head[i]);
    length |= static_cast<std::uint64_t>(byte & 0x7fu) << (7 * i);
    if ((byte & 0x80u) == 0) return std::make_pair(length, i + 1);
  }
  return std::nullopt;  // incomplete, or too long: the decoder fails the latter
}

}  // namespace

TcpSession::TcpSession(tcp::socket socket, SessionContext context)
    : Session(socket.get_executor(), context),
      socket_(std::move(socket)),
      read_buffer_(64 * 1024),
      decoder_(wire::DelimitedDecoderOptions{
          std::max(context.limits.max_message_size, context.limits.max_upload_size)}) {}

void TcpSession::begin() {
  error_code ec;
  socket_.set_option(tcp::no_delay(true), ec);
  if (ec) spdlog::warn("session {}: TCP_NODELAY: {}", peer(), ec.message());
  do_read();
}

void TcpSession::do_read() {
  socket_.async_read_some(asio::buffer(read_buffer_),
                          [self = self()](error_code ec, std::size_t n) { self->on_read(ec, n); });
}

bool TcpSession::allows(std::uint64_t length, std::string_view head, bool is_whole) {
  switch (check_size(length, head, is_whole)) {
    case SizeCheck::kAllowed:
      is_head_allowed_ = !is_whole;
      return true;
    case SizeCheck::kUndecided:
      return true;
    case SizeCheck::kRefused:
      break;
  }
  return false;
}

void TcpSession::on_read(error_code ec, std::size_t n) {
  if (ec) return fail(ec, "read");
  if (!is_reading()) return;
  const std::string_view chunk(read_buffer_.data(), n);
  const std::uint64_t chunk_start = stream_in_;
  stream_in_ += n;
  on_bytes_read();
  decoder_.append(chunk);
  for (;;) {
    const std::size_t before = decoder_.buffered_size();
    const wire::DecodeResult result = decoder_.next();
    if (result.status == wire::DecodeStatus::kNeedMoreData) break;
    if (result.status == wire::DecodeStatus::kFailed) {
      const bool is_too_large = decoder_.error().find("exceeds") != std::string::npos;
      return refuse(is_too_large ? BadInput::kMessageTooLarge : BadInput::kMalformedEnvelope,
                    "session " + peer() + ": broken stream, closing: " + decoder_.error());
    }
    stream_out_ += before - decoder_.buffered_size();
    if (!is_head_allowed_ && !allows(result.message.size(), result.message, true)) return;
    is_head_allowed_ = false;
    on_message(result.message);  // a message that is no Envelope is counted; the stream goes on
    if (!is_reading()) return;
  }
  if (decoder_.buffered_size() == 0) {
    head_start_ = stream_out_;
    head_.clear();
  } else {
    remember_head(chunk, chunk_start);
    if (!is_head_allowed_) {
      if (const auto prefix = length_prefix(head_)) {
        if (!allows(prefix->first, std::string_view(head_).substr(prefix->second), false)) return;
      }
    }
  }
  account_buffered();
  if (is_stopped()) return;
  do_read();
}

void TcpSession::remember_head(std::string_view chunk, std::uint64_t chunk_start) {
  if (head_start_ != stream_out_) {  // a new partial message began in this chunk
    head_start_ = stream_out_;
    head_.assign(chunk.substr(static_cast<std::size_t>(stream_out_ - chunk_start), kHeadSize));
    is_head_allowed_ = false;
    on_message_started();
  } else if (head_.empty()) {  // it begins at this chunk
    head_.assign(chunk.substr(0, kHeadSize));
    on_message_started();
  } else if (head_.size() < kHeadSize) {
    head_.append(chunk.substr(0, kHeadSize - head_.size()));
  }
}

void TcpSession::write(const std::vector<std::shared_ptr<const std::string>>& messages) {
  buffers_.clear();
  for (const auto& bytes : messages) buffers_.push_back(asio::buffer(*bytes));
  asio::async_write(socket_, buffers_,
                    [self = self()](error_code ec, std::size_t) { self->on_written(ec); });
}

void TcpSession::close_transport() {
  decoder_ = wire::DelimitedDecoder();  // frees a partial message's bytes at once
  head_ = std::string();
  error_code ignored;
  socket_.shutdown(tcp::socket::shutdown_both, ignored);
  socket_.close(ignored);
}

}  // namespace facerelay::server
