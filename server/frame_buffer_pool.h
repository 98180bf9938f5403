#pragma once
// The buffers a rig encodes its frames into, reused once every subscriber is done with
// them. A frame of the ICT head is 320 kB in float32: a fresh std::string per frame is a
// large allocation (an mmap and its page faults in glibc) and a zero fill of every byte
// before the encoder overwrites them. A buffer handed to subscribers comes back to the
// pool when its last subscriber has written it and let go: the pool holds the only
// reference left.

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

namespace facerelay::server {

/// Not thread-safe: one per rig strand. The buffers it hands out may be released on any
/// thread.
class FrameBufferPool {
 public:
  /// Keeps at most `capacity` buffers, added only when every kept one is in use (so an
  /// idle pool holds as many as were ever in use at once); beyond that a buffer is
  /// allocated for one frame and freed by its last holder.
  explicit FrameBufferPool(std::size_t capacity = kDefaultCapacity);

  /// A buffer nobody else holds, its contents unspecified (a reused one keeps its bytes
  /// and capacity). Give it on as `shared_ptr<const std::string>`.
  std::shared_ptr<std::string> acquire();

  /// Buffers reused and allocated so far.
  std::size_t reused() const { return reused_; }
  std::size_t allocated() const { return allocated_; }

  static constexpr std::size_t kDefaultCapacity = 8;

 private:
  const std::size_t capacity_;
  std::vector<std::shared_ptr<std::string>> buffers_;
  std::size_t next_ = 0;  // where the search for a free buffer starts
  std::size_t reused_ = 0;
  std::size_t allocated_ = 0;
};

}  // namespace facerelay::server
