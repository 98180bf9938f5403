#pragma once
// What a rig fans its frames out to: anything that queues serialized frames for a peer
// (a TCP session today). Kept apart so that rig_channel knows nothing of sockets.

#include <memory>
#include <string>

namespace facerelay::server {

/// A receiver of a rig's encoded frames.
class Subscriber {
 public:
  virtual ~Subscriber() = default;
  /// Queues one frame's final wire bytes. Thread-safe, must not block: a full queue
  /// drops its oldest frame (and counts it).
  virtual void deliver(std::shared_ptr<const std::string> frame) = 0;
};

}  // namespace facerelay::server
