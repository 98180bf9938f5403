#pragma once
// What the daemon refuses from the network, counted by reason, and logged at a rate limit
// so that a flood of bad input neither fills the log nor goes unseen.

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "server/rate_limiter.h"

namespace facerelay::server {

/// Why a piece of input was dropped (or, for kNanPositions, partly ignored).
enum class BadInput : std::size_t {
  kMalformedDatagram,    ///< a UDP datagram that is not a `Datagram` (or a bad fragment)
  kMalformedEnvelope,    ///< a TCP message that is not an `Envelope`, or a broken stream
  kUndescribedSource,    ///< a frame from a source whose description was never received
  kUnknownRevision,      ///< a frame naming a description revision not (yet) received
  kUnspecifiedUnit,      ///< a description (and its frames) with LENGTH_UNIT_UNSPECIFIED
  kWrongMarkerCount,     ///< marker_count differs from the description's marker names
  kMalformedMarkers,     ///< positions or validity of the wrong size
  kNanPositions,         ///< a marker marked valid with a NaN or infinite coordinate;
                         ///< the marker is used as invalid, the frame goes on
  kStaleFrame,           ///< a duplicate or late frame (older than one already applied)
  kUncalibrated,         ///< a frame for a rig whose bound source has no neutral yet
  kApplyFailed,          ///< the rig's `RemapStage` threw on a frame
  kUnsupportedProtocol,  ///< a Hello announcing a protocol version the daemon does not speak
  // The limits of ServerOptions (options.h); each closes or refuses what it names.
  kConnectionLimit,     ///< a TCP connection past max_connections, refused
  kAcceptError,         ///< accept failed (descriptors exhausted): retried after a backoff
  kMessageTooLarge,     ///< a length over max_message_size that is not an allowed upload
  kBufferBudget,        ///< incomplete messages over max_buffered_bytes: connection closed
  kMessageTimeout,      ///< a message not complete within message_timeout
  kHandshakeTimeout,    ///< no Hello within handshake_timeout
  kIdleTimeout,         ///< a silent connection past idle_timeout
  kReplyBacklog,        ///< replies over max_reply_bytes queued for a connection not reading
  kSequenceJump,        ///< a frame's sequence beyond max_sequence_jump: dropped
  kImplausibleMarkers,  ///< a valid marker out of the plausible range: used as invalid
  kRigOverloaded,       ///< a frame dropped unapplied: its rig had 8 frames waiting
  kUnauthorized,        ///< a request without the control token (or not from loopback)
  kRigPathRefused,      ///< a rig_path outside the rig directory, too big, or no rig file
  kMetricsEvicted,      ///< an idle metrics connection closed to let a new one in
  kWriteTimeout,        ///< a write not done within message_timeout (a peer not reading)
  kTextMessage,         ///< a WebSocket text message (envelopes are binary messages)
  kOriginRefused,       ///< a WebSocket upgrade from another origin's page (websocket_origin.h)
  kViewerPathRefused,   ///< a viewer path outside the viewer directory, or too large a file
  kStrayFrameAck,       ///< a FrameAck of a rig not subscribed to with frames_in_flight
  kReplyTooLarge,       ///< one reply over max_reply_bytes: answered RESOURCE_EXHAUSTED instead
  // Live Link Face datagrams (live_link_face_listener.h, wire/live_link_face_packet.h).
  kLiveLinkFaceShort,         ///< shorter than the shortest datagram (25 bytes)
  kLiveLinkFaceTruncated,     ///< a field past the end, a bad string length, trailing bytes
  kLiveLinkFaceWrongVersion,  ///< a packet version other than 6
  kLiveLinkFaceWrongCount,    ///< a curve count other than 61
  kLiveLinkFaceNonFinite,     ///< a NaN or infinite curve or subframe, a rate not positive
  kLiveLinkFaceDeviceLimit,   ///< a datagram of a new device past live_link_face_max_devices
  // The NatNet client (natnet_client.h): datagrams from an OptiTrack server, dropped.
  kNatnetShort,           ///< fewer than the 4 bytes of a NatNet header
  kNatnetTruncated,       ///< a NatNet packet whose byte count or a field runs past its end
  kNatnetWrongVersion,    ///< a server speaking a NatNet version other than 3.x or 4.x
  kNatnetWrongCount,      ///< a negative or impossible count, or a 4.1 block size that disagrees
  kNatnetUnknownMessage,  ///< a NatNet message id the client does not expect
  kNatnetForeignSender,   ///< a datagram on the unicast socket from another host or port
  kNatnetUndescribed,     ///< a frame before the server's description or model definitions
  // The NATS bus (nats_bus.h): messages of the daemon not published.
  kNatsBacklog,        ///< a message that would pass nats_max_pending_bytes waiting: dropped
  kNatsPublishFailed,  ///< not connected, over the server's max_payload, or libnats refused it
  // A cluster node (--nats-node, remote_source.h): marker frames of other nodes' sources.
  kRemoteSourceDropped,  ///< a remote source's message libnats dropped: this node fell behind
  kSourceIdConflict,     ///< a source's message from another node while it comes in here too
  kCount
};

/// A short name of `reason` for logs and metrics labels ("wrong_marker_count").
std::string_view bad_input_name(BadInput reason);

/// The counters of every BadInput reason and their rate-limited log. Thread-safe.
class BadInputCounters {
 public:
  BadInputCounters();

  /// Counts `reason` and logs `detail` (spdlog warning) unless the reason's rate limit
  /// (a burst of 5, then one a second) holds it back; the next logged line says how many
  /// were suppressed.
  void report(BadInput reason, const std::string& detail);

  /// How many inputs were dropped for `reason` since the start.
  std::uint64_t count(BadInput reason) const;

 private:
  std::array<std::atomic<std::uint64_t>, static_cast<std::size_t>(BadInput::kCount)> counts_{};
  std::mutex log_mutex_;
  std::vector<RateLimiter> limiters_;  // under log_mutex_
};

}  // namespace facerelay::server
