#pragma once
// The work waiting for one rig's strand: its frames, bounded, and its calibrations, in
// the order they were posted. Posting straight to an Asio strand queues without bound: a
// rig slower than its source (a heavy rig, a starved machine) would fall further behind
// with every frame, and each of them would still be applied and sent, later and later.
// Here at most `max_frames` frames wait; a new frame beyond that drops the oldest waiting
// one, which is the least useful to a live renderer. Calibrations are never dropped and
// keep their place among the frames.

#include <cstddef>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>

#include "server/marker_sample.h"

namespace facerelay::server {

class RigMailbox {
 public:
  /// One piece of work: a frame to apply, or (frame null) a control function.
  struct Item {
    std::shared_ptr<const MarkerSample> frame;
    std::function<void()> control;
  };

  /// What a post did.
  struct Posted {
    /// The caller must schedule a drain on the strand: the mailbox was idle.
    bool schedule_drain = false;
    /// The frame dropped to make room, if any.
    std::shared_ptr<const MarkerSample> dropped;
  };

  /// \pre max_frames >= 1
  explicit RigMailbox(std::size_t max_frames);

  Posted post_frame(std::shared_ptr<const MarkerSample> frame);
  Posted post_control(std::function<void()> control);

  /// The oldest item; when there is none, the mailbox becomes idle (the next post asks
  /// for a drain) and the result is empty. Called by the drain on the strand.
  std::optional<Item> take();

  std::size_t max_frames() const { return max_frames_; }

  /// Frames that wait at most: 8 frames are 67 ms of a 120 Hz source.
  static constexpr std::size_t kDefaultMaxFrames = 8;

 private:
  Posted schedule(std::unique_lock<std::mutex>& lock);

  const std::size_t max_frames_;
  std::mutex mutex_;
  std::deque<Item> items_;
  std::size_t frames_ = 0;  // frames among items_
  bool draining_ = false;   // a drain is scheduled or running
};

}  // namespace facerelay::server
