#include "clients/lib/marker_source.h"

#include <string>
#include <vector>

#include <boost/asio/ip/address.hpp>

#include "clients/lib/errors.h"
#include "proto/wire/framing.h"

namespace facerelay::client {

namespace {

namespace asio = boost::asio;
using boost::asio::ip::udp;

}  // namespace

UdpSource::UdpSource(const UdpSourceOptions& options, const v1::StreamDescription& description)
    : options_(options), socket_(io_) {
  boost::system::error_code ec;
  udp::resolver resolver(io_);
  const udp::resolver::results_type endpoints =
      resolver.resolve(options_.host, std::to_string(options_.port), ec);
  if (ec || endpoints.empty()) {
    throw ConnectionError("UdpSource: cannot resolve '" + options_.host + "': " + ec.message());
  }
  target_ = *endpoints.begin();
  socket_.open(target_.protocol(), ec);
  if (ec) throw ConnectionError("UdpSource: cannot open a UDP socket: " + ec.message());
  describe(description);
}

void UdpSource::describe(const v1::StreamDescription& description) {
  description_ = description;
  send_description();
}

void UdpSource::send_description() {
  datagram_.Clear();
  *datagram_.mutable_stream_description() = description_;
  datagram_.SerializeToString(&serialized_);
  described_at_ = std::chrono::steady_clock::now();
  ++counters_.descriptions;
  if (serialized_.size() <= options_.max_datagram_size) return send_datagram(serialized_);
  wire::SplitOptions split;
  split.max_datagram_size = options_.max_datagram_size;
  for (const std::string& piece :
       wire::split_datagram(serialized_, description_.source_id(), next_message_id_++, split)) {
    send_datagram(piece);
  }
}

void UdpSource::send(const v1::MarkerFrame& frame) {
  if (std::chrono::steady_clock::now() - described_at_ >= options_.description_interval)
    send_description();
  datagram_.Clear();
  *datagram_.mutable_marker_frame() = frame;
  datagram_.SerializeToString(&serialized_);
  ++counters_.frames;
  if (serialized_.size() <= options_.max_datagram_size) return send_datagram(serialized_);
  ++counters_.fragmented_frames;
  wire::SplitOptions split;
  split.max_datagram_size = options_.max_datagram_size;
  for (const std::string& piece :
       wire::split_datagram(serialized_, frame.source_id(), next_message_id_++, split)) {
    send_datagram(piece);
  }
}

void UdpSource::send_datagram(std::string_view bytes) {
  boost::system::error_code ec;
  socket_.send_to(asio::buffer(bytes.data(), bytes.size()), target_, 0, ec);
  // A refused datagram (ICMP port unreachable from an earlier send) is what UDP does
  // when the daemon is not up yet: the next frames go on.
  if (ec && ec != asio::error::connection_refused) {
    throw ConnectionError("UdpSource: sending to " + options_.host + ":" +
                          std::to_string(options_.port) + " failed: " + ec.message());
  }
  ++counters_.datagrams;
  counters_.bytes += bytes.size();
}

TcpSource::TcpSource(const ConnectOptions& options, const v1::StreamDescription& description)
    : stream_(options) {
  describe(description);
}

void TcpSource::describe(const v1::StreamDescription& description) {
  envelope_.Clear();
  *envelope_.mutable_stream_description() = description;
  stream_.send(envelope_);
  ++counters_.descriptions;
  counters_.bytes += wire::delimited_size(envelope_);
}

void TcpSource::send(const v1::MarkerFrame& frame) {
  envelope_.Clear();
  *envelope_.mutable_marker_frame() = frame;
  stream_.send(envelope_);
  ++counters_.frames;
  counters_.bytes += wire::delimited_size(envelope_);
}

}  // namespace facerelay::client
