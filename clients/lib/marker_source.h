#pragma once
// Capture sources: a stream description once, then marker frames, to facerelayd over UDP
// (one `Datagram` per frame, split into `Fragment`s above 1,400 bytes, the description
// re-sent about once a second since UDP may lose it) or over TCP (`Envelope`s on a
// greeted connection).

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>

#include "clients/lib/envelope_stream.h"
#include "proto/facerelay.pb.h"
#include "proto/wire/fragmentation.h"

namespace facerelay::client {

/// What a source sent since it was made.
struct SourceCounters {
  std::uint64_t frames = 0;             ///< marker frames sent
  std::uint64_t descriptions = 0;       ///< stream descriptions sent (first and repeats)
  std::uint64_t datagrams = 0;          ///< UDP datagrams sent (0 over TCP)
  std::uint64_t fragmented_frames = 0;  ///< frames split into fragments (UDP)
  std::uint64_t bytes = 0;              ///< payload bytes written to the socket
};

/// A marker stream to the daemon. The frames must carry the description's source id and
/// revision (take_frames.h fills them); the source sends them as they are, so a test can
/// send a deliberately broken one.
class MarkerSource {
 public:
  virtual ~MarkerSource() = default;

  /// Sends `description` now and uses it from here on (a changed stream: raise its
  /// revision).
  virtual void describe(const v1::StreamDescription& description) = 0;

  /// Sends one frame.
  virtual void send(const v1::MarkerFrame& frame) = 0;

  virtual const SourceCounters& counters() const = 0;
};

/// Options of a UdpSource.
struct UdpSourceOptions {
  /// The daemon's host and UDP port. Default 127.0.0.1:7400.
  std::string host = "127.0.0.1";
  std::uint16_t port = 7400;
  /// The description is sent again before a frame when it was last sent this long ago.
  /// Default 1 s.
  std::chrono::nanoseconds description_interval = std::chrono::seconds(1);
  /// Largest datagram, bytes: larger serialized frames are fragmented. Default 1,400.
  std::size_t max_datagram_size = wire::kMaxDatagramSize;
};

/// A source over UDP.
class UdpSource final : public MarkerSource {
 public:
  /// Opens the socket and sends `description`.
  /// \throw ConnectionError when the host does not resolve or the socket cannot be opened.
  UdpSource(const UdpSourceOptions& options, const v1::StreamDescription& description);

  void describe(const v1::StreamDescription& description) override;

  /// Sends the frame, first the description again when its interval has passed. A frame
  /// whose serialized `Datagram` exceeds max_datagram_size goes as fragments
  /// (wire::split_datagram), each fragmented frame with a new message id.
  /// \throw ConnectionError when the socket fails.
  void send(const v1::MarkerFrame& frame) override;

  /// Sends `bytes` as one datagram, whatever they hold (tests of malformed input).
  void send_datagram(std::string_view bytes);

  const SourceCounters& counters() const override { return counters_; }

 private:
  void send_description();

  UdpSourceOptions options_;
  boost::asio::io_context io_;
  boost::asio::ip::udp::socket socket_;
  boost::asio::ip::udp::endpoint target_;
  v1::StreamDescription description_;
  std::chrono::steady_clock::time_point described_at_;
  std::uint32_t next_message_id_ = 1;
  v1::Datagram datagram_;  // reused
  std::string serialized_;
  SourceCounters counters_;
};

/// A source over TCP: its own greeted Envelope stream.
class TcpSource final : public MarkerSource {
 public:
  /// Connects (EnvelopeStream) and sends `description`.
  /// \throw as EnvelopeStream's constructor.
  TcpSource(const ConnectOptions& options, const v1::StreamDescription& description);

  void describe(const v1::StreamDescription& description) override;

  /// \throw TimeoutError when the daemon takes no bytes within the connection's timeout;
  ///        ConnectionError when the connection failed.
  void send(const v1::MarkerFrame& frame) override;

  const SourceCounters& counters() const override { return counters_; }

  EnvelopeStream& stream() { return stream_; }

 private:
  EnvelopeStream stream_;
  v1::Envelope envelope_;  // reused
  SourceCounters counters_;
};

}  // namespace facerelay::client
