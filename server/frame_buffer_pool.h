#pragma once
// The buffers a rig encodes its frames into, reused once every subscriber is done with
// them. A frame of the ICT head is 320 kB in float32: a fresh std::string per frame is a
// large allocation (an mmap and its page faults in glibc) and a zero fill of every byte
// before the encoder overwrites them. A buffer handed out returns to the pool when its
// last holder (a subscriber's queue, a write in flight) lets go of it, on whatever thread
// that is: the buffer's deleter puts it back under the pool's lock, which also orders that
// holder's reads before the next frame's writes.

#include <cstddef>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace facerelay::server {

/// acquire() is for one thread at a time (a rig's strand); buffers may be released on any
/// thread, also after the pool is gone (they are then freed).
class FrameBufferPool {
 public:
  /// Keeps at most `capacity` released buffers for reuse (so an idle pool holds at most
  /// that many); a buffer released beyond that is freed.
  explicit FrameBufferPool(std::size_t capacity = kDefaultCapacity);

  /// A buffer nobody else holds, its contents unspecified (a reused one keeps its bytes
  /// and capacity). Give it on as `shared_ptr<const std::string>`.
  std::shared_ptr<std::string> acquire();

  /// Buffers reused and allocated so far.
  std::size_t reused() const;
  std::size_t allocated() const;

  static constexpr std::size_t kDefaultCapacity = 8;

 private:
  struct Shelf {
    explicit Shelf(std::size_t capacity) : capacity(capacity) {}
    const std::size_t capacity;
    std::mutex mutex;
    std::vector<std::unique_ptr<std::string>> free;
    std::size_t reused = 0;
    std::size_t allocated = 0;
  };

  // Shared with the deleters of the buffers handed out, which may outlive the pool.
  std::shared_ptr<Shelf> shelf_;
};

}  // namespace facerelay::server
