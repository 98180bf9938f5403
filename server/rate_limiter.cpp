#include "server/rate_limiter.h"

#include <algorithm>
#include <utility>

namespace facerelay::server {

RateLimiter::RateLimiter(std::uint32_t burst, std::chrono::nanoseconds interval)
    : burst_(std::max<std::uint32_t>(burst, 1)),
      interval_(std::max(interval, std::chrono::nanoseconds(1))),
      tokens_(burst_) {}

bool RateLimiter::allow(std::chrono::nanoseconds now) {
  if (last_ != std::chrono::nanoseconds::min() && now > last_) {
    const double refill =
        static_cast<double>((now - last_).count()) / static_cast<double>(interval_.count());
    tokens_ = std::min<double>(burst_, tokens_ + refill);
  }
  if (last_ == std::chrono::nanoseconds::min() || now > last_) last_ = now;
  if (tokens_ >= 1.0) {
    tokens_ -= 1.0;
    return true;
  }
  ++suppressed_;
  return false;
}

std::uint64_t RateLimiter::take_suppressed() { return std::exchange(suppressed_, 0); }

}  // namespace facerelay::server
