#pragma once
// A small token bucket for logging bad input without flooding the log: a burst of
// messages, then at most one per interval; what was held back is counted.

#include <chrono>
#include <cstdint>

namespace facerelay::server {

/// Allows `burst` events at once and then one more per `interval`. Not thread-safe: one
/// limiter per reason, used under the lock of whatever it limits. Time is passed in, so
/// tests need no clock.
class RateLimiter {
 public:
  /// \pre burst >= 1, interval > 0
  RateLimiter(std::uint32_t burst, std::chrono::nanoseconds interval);

  /// True when an event at time `now` (any monotonic clock) may be logged; otherwise
  /// counts it as suppressed.
  bool allow(std::chrono::nanoseconds now);

  /// Events refused since the last allowed one: log it with the next allowed message.
  /// `allow` returning true resets it after the caller read it with `take_suppressed`.
  std::uint64_t take_suppressed();

 private:
  std::uint32_t burst_;
  std::chrono::nanoseconds interval_;
  double tokens_;
  std::chrono::nanoseconds last_ = std::chrono::nanoseconds::min();
  std::uint64_t suppressed_ = 0;
};

}  // namespace facerelay::server
