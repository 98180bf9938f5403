#pragma once
// Flow control of a connection's frame shares (SubscribeRequest.frames_in_flight): per
// share, how many frames may be on the way to the client unacknowledged, and how many
// are. A share without a limit is not flow-controlled. Not thread-safe: the session's
// strand owns it.

#include <cstdint>
#include <unordered_map>

namespace facerelay::server {

class FrameCredits {
 public:
  /// The largest `frames_in_flight` a subscription may ask for.
  static constexpr std::uint32_t kMaxFramesInFlight = 64;

  /// Limits `share` to `frames_in_flight` unacknowledged frames, none outstanding yet;
  /// 0 removes the limit.
  void set_limit(std::uint64_t share, std::uint32_t frames_in_flight);
  /// Forgets `share` (unsubscribed).
  void remove(std::uint64_t share) { shares_.erase(share); }

  /// True when `share` has a limit.
  bool is_controlled(std::uint64_t share) const { return shares_.contains(share); }
  /// True when `share` may send no frame until an acknowledgement.
  bool is_blocked(std::uint64_t share) const;
  /// A frame of `share` was handed to the transport.
  void on_sent(std::uint64_t share);
  /// The client consumed `frame_count` frames of `share`; false when `share` has no limit.
  /// The outstanding count never goes below 0 (a client cannot buy more than the limit).
  bool acknowledge(std::uint64_t share, std::uint32_t frame_count);
  /// Frames of `share` sent and not acknowledged (0 without a limit).
  std::uint32_t outstanding(std::uint64_t share) const;

 private:
  struct Share {
    std::uint32_t limit = 0;
    std::uint32_t outstanding = 0;
  };
  std::unordered_map<std::uint64_t, Share> shares_;
};

}  // namespace facerelay::server
