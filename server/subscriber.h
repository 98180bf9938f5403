#pragma once
// What a rig fans its frames out to: anything that queues serialized frames for a peer
// (a TCP session today). Kept apart so that rig_channel knows nothing of sockets.

#include <cstdint>
#include <memory>
#include <string>

namespace facerelay::server {

/// A receiver of a rig's encoded frames.
class Subscriber {
 public:
  virtual ~Subscriber() = default;
  /// Queues one frame of rig `rig_id` as its final wire bytes. Thread-safe, must not
  /// block: when the rig's frames fill their share of the queue, the oldest of them is
  /// dropped (and counted); other rigs' frames are not touched.
  virtual void deliver(std::uint32_t rig_id, std::shared_ptr<const std::string> frame) = 0;
};

}  // namespace facerelay::server
