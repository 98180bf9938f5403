#include "server/frame_buffer_pool.h"

#include <atomic>

namespace facerelay::server {

FrameBufferPool::FrameBufferPool(std::size_t capacity) : capacity_(capacity) {
  buffers_.reserve(capacity_);
}

std::shared_ptr<std::string> FrameBufferPool::acquire() {
  // Oldest first: the buffer handed out longest ago is the likeliest to be free.
  for (std::size_t k = 0; k < buffers_.size(); ++k) {
    const std::size_t i = (next_ + k) % buffers_.size();
    if (buffers_[i].use_count() == 1) {
      // The last holder let go with a release decrement; the acquire fence orders its
      // reads of the bytes before our writes (use_count() itself is a relaxed load).
      std::atomic_thread_fence(std::memory_order_acquire);
      next_ = (i + 1) % buffers_.size();
      ++reused_;
      return buffers_[i];
    }
  }
  auto buffer = std::make_shared<std::string>();
  ++allocated_;
  if (buffers_.size() < capacity_) buffers_.push_back(buffer);
  return buffer;
}

}  // namespace facerelay::server
