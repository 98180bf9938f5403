#include "server/rig_mailbox.h"

#include <algorithm>
#include <stdexcept>
#include <utility>

namespace facerelay::server {

RigMailbox::RigMailbox(std::size_t max_frames) : max_frames_(max_frames) {
  if (max_frames_ == 0) throw std::invalid_argument("RigMailbox: max_frames must be at least 1");
}

RigMailbox::Posted RigMailbox::post_frame(std::shared_ptr<const MarkerSample> frame) {
  std::unique_lock lock(mutex_);
  Posted posted;
  if (frames_ == max_frames_) {
    const auto oldest =
        std::find_if(items_.begin(), items_.end(), [](const Item& item) { return item.frame; });
    posted.dropped = std::move(oldest->frame);
    items_.erase(oldest);
    --frames_;
  }
  items_.push_back(Item{std::move(frame), {}});
  ++frames_;
  posted.schedule_drain = schedule(lock).schedule_drain;
  return posted;
}

RigMailbox::Posted RigMailbox::post_control(std::function<void()> control) {
  std::unique_lock lock(mutex_);
  items_.push_back(Item{nullptr, std::move(control)});
  return schedule(lock);
}

RigMailbox::Posted RigMailbox::schedule(std::unique_lock<std::mutex>&) {
  Posted posted;
  posted.schedule_drain = !draining_;
  draining_ = true;
  return posted;
}

std::optional<RigMailbox::Item> RigMailbox::take() {
  std::lock_guard lock(mutex_);
  if (items_.empty()) {
    draining_ = false;
    return std::nullopt;
  }
  Item item = std::move(items_.front());
  items_.pop_front();
  if (item.frame) --frames_;
  return item;
}

}  // namespace facerelay::server
