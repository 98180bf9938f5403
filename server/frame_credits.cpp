#include "server/frame_credits.h"

#include <algorithm>

namespace facerelay::server {

void FrameCredits::set_limit(std::uint64_t share, std::uint32_t frames_in_flight) {
  if (frames_in_flight == 0) {
    shares_.erase(share);
    return;
  }
  shares_[share] = Share{std::min(frames_in_flight, kMaxFramesInFlight), 0};
}

bool FrameCredits::is_blocked(std::uint64_t share) const {
  const auto it = shares_.find(share);
  return it != shares_.end() && it->second.outstanding >= it->second.limit;
}

void FrameCredits::on_sent(std::uint64_t share) {
  const auto it = shares_.find(share);
  if (it != shares_.end()) ++it->second.outstanding;
}

bool FrameCredits::acknowledge(std::uint64_t share, std::uint32_t frame_count) {
  const auto it = shares_.find(share);
  if (it == shares_.end()) return false;
  it->second.outstanding -= std::min(frame_count, it->second.outstanding);
  return true;
}

std::uint32_t FrameCredits::outstanding(std::uint64_t share) const {
  const auto it = shares_.find(share);
  return it == shares_.end() ? 0 : it->second.outstanding;
}

}  // namespace facerelay::server
