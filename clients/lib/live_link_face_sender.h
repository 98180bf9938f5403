#pragma once
// Sends a Live Link Face CSV take as the iPhone app streams it: one UDP datagram per row
// (proto/wire/live_link_face_packet.h), for facerelay-replay --live-link-face and the
// tests.

#include <cstddef>
#include <cstdint>
#include <string>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>

#include "core/take.h"
#include "proto/wire/live_link_face_packet.h"

namespace facerelay::client {

/// Row f of a Live Link Face take (read_live_link_csv) as the app's datagram: the 61
/// curves matched by name (the CSV orders JawLeft/JawRight and MouthLeft/MouthRight
/// differently), the frame time the row's timecode as frame number and subframe at the
/// timecode's rate (60/1 for the app's takes), header-only (no curves) at a lost-tracking
/// row. A row without a timecode gets frame time timestamps_s[f] at 60 frames per second.
/// \throw InvalidInputError when the take lacks one of the 61 curves, f is out of range,
///        or a string is longer than wire::kLiveLinkFaceMaxStringBytes.
wire::LiveLinkFacePacket live_link_face_packet(const Take& take, std::size_t f,
                                               const std::string& device_id,
                                               const std::string& subject_name);

/// A UDP socket that sends datagrams to the daemon's Live Link Face port.
class LiveLinkFaceSender {
 public:
  /// \throw ConnectionError when the host does not resolve or the socket cannot be opened.
  LiveLinkFaceSender(const std::string& host, std::uint16_t port);

  /// Encodes and sends one datagram. \throw ConnectionError when the socket fails.
  void send(const wire::LiveLinkFacePacket& packet);
  /// Sends raw bytes as one datagram (for malformed-input tests).
  void send_bytes(const std::string& bytes);

  std::uint64_t datagrams() const { return datagrams_; }
  std::uint64_t bytes() const { return bytes_; }

 private:
  boost::asio::io_context io_;
  boost::asio::ip::udp::socket socket_;
  boost::asio::ip::udp::endpoint target_;
  std::string buffer_;
  std::uint64_t datagrams_ = 0;
  std::uint64_t bytes_ = 0;
};

}  // namespace facerelay::client
