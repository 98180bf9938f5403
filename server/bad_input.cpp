#include "server/bad_input.h"

#include <chrono>

#include <spdlog/spdlog.h>

namespace facerelay::server {

std::string_view bad_input_name(BadInput reason) {
  switch (reason) {
    case BadInput::kMalformedDatagram:
      return "malformed_datagram";
    case BadInput::kMalformedEnvelope:
      return "malformed_envelope";
    case BadInput::kUndescribedSource:
      return "undescribed_source";
    case BadInput::kUnknownRevision:
      return "unknown_revision";
    case BadInput::kUnspecifiedUnit:
      return "unspecified_unit";
    case BadInput::kWrongMarkerCount:
      return "wrong_marker_count";
    case BadInput::kMalformedMarkers:
      return "malformed_markers";
    case BadInput::kNanPositions:
      return "nan_positions";
    case BadInput::kStaleFrame:
      return "stale_frame";
    case BadInput::kUncalibrated:
      return "uncalibrated";
    case BadInput::kApplyFailed:
      return "apply_failed";
    case BadInput::kUnsupportedProtocol:
      return "unsupported_protocol";
    case BadInput::kConnectionLimit:
      return "connection_limit";
    case BadInput::kAcceptError:
      return "accept_error";
    case BadInput::kMessageTooLarge:
      return "message_too_large";
    case BadInput::kBufferBudget:
      return "buffer_budget";
    case BadInput::kMessageTimeout:
      return "message_timeout";
    case BadInput::kHandshakeTimeout:
      return "handshake_timeout";
    case BadInput::kIdleTimeout:
      return "idle_timeout";
    case BadInput::kReplyBacklog:
      return "reply_backlog";
    case BadInput::kSequenceJump:
      return "sequence_jump";
    case BadInput::kImplausibleMarkers:
      return "implausible_markers";
    case BadInput::kRigOverloaded:
      return "rig_overloaded";
    case BadInput::kUnauthorized:
      return "unauthorized";
    case BadInput::kRigPathRefused:
      return "rig_path_refused";
    case BadInput::kMetricsEvicted:
      return "metrics_evicted";
    case BadInput::kWriteTimeout:
      return "write_timeout";
    case BadInput::kTextMessage:
      return "websocket_text";
    case BadInput::kOriginRefused:
      return "origin_refused";
    case BadInput::kViewerPathRefused:
      return "viewer_path_refused";
    case BadInput::kStrayFrameAck:
      return "stray_frame_ack";
    case BadInput::kReplyTooLarge:
      return "reply_too_large";
    case BadInput::kLiveLinkFaceShort:
      return "live_link_face_short";
    case BadInput::kLiveLinkFaceTruncated:
      return "live_link_face_truncated";
    case BadInput::kLiveLinkFaceWrongVersion:
      return "live_link_face_wrong_version";
    case BadInput::kLiveLinkFaceWrongCount:
      return "live_link_face_wrong_count";
    case BadInput::kLiveLinkFaceNonFinite:
      return "live_link_face_non_finite";
    case BadInput::kLiveLinkFaceDeviceLimit:
      return "live_link_face_device_limit";
    case BadInput::kNatnetShort:
      return "natnet_short";
    case BadInput::kNatnetTruncated:
      return "natnet_truncated";
    case BadInput::kNatnetWrongVersion:
      return "natnet_wrong_version";
    case BadInput::kNatnetWrongCount:
      return "natnet_wrong_count";
    case BadInput::kNatnetUnknownMessage:
      return "natnet_unknown_message";
    case BadInput::kNatnetForeignSender:
      return "natnet_foreign_sender";
    case BadInput::kNatnetUndescribed:
      return "natnet_undescribed";
    case BadInput::kNatsBacklog:
      return "nats_backlog";
    case BadInput::kNatsPublishFailed:
      return "nats_publish_failed";
    case BadInput::kRemoteSourceDropped:
      return "remote_source_dropped";
    case BadInput::kSourceIdConflict:
      return "source_id_conflict";
    case BadInput::kCount:
      break;
  }
  return "unknown";
}

BadInputCounters::BadInputCounters() {
  for (std::size_t i = 0; i < static_cast<std::size_t>(BadInput::kCount); ++i) {
    limiters_.emplace_back(5, std::chrono::seconds(1));
  }
}

void BadInputCounters::report(BadInput reason, const std::string& detail) {
  const auto index = static_cast<std::size_t>(reason);
  counts_[index].fetch_add(1, std::memory_order_relaxed);
  const auto now = std::chrono::steady_clock::now().time_since_epoch();
  std::lock_guard lock(log_mutex_);
  RateLimiter& limiter = limiters_[index];
  if (!limiter.allow(now)) return;
  const std::uint64_t suppressed = limiter.take_suppressed();
  if (suppressed == 0) {
    spdlog::warn("{}: {}", bad_input_name(reason), detail);
  } else {
    spdlog::warn("{}: {} ({} more suppressed)", bad_input_name(reason), detail, suppressed);
  }
}

std::uint64_t BadInputCounters::count(BadInput reason) const {
  return counts_[static_cast<std::size_t>(reason)].load(std::memory_order_relaxed);
}

}  // namespace facerelay::server
