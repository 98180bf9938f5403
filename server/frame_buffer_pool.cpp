#include "server/frame_buffer_pool.h"

#include <utility>

namespace facerelay::server {

FrameBufferPool::FrameBufferPool(std::size_t capacity) : shelf_(std::make_shared<Shelf>(capacity)) {
  shelf_->free.reserve(capacity);
}

std::shared_ptr<std::string> FrameBufferPool::acquire() {
  std::unique_ptr<std::string> buffer;
  {
    std::lock_guard lock(shelf_->mutex);
    if (!shelf_->free.empty()) {
      buffer = std::move(shelf_->free.back());
      shelf_->free.pop_back();
      ++shelf_->reused;
    } else {
      ++shelf_->allocated;
    }
  }
  if (!buffer) buffer = std::make_unique<std::string>();
  const std::weak_ptr<Shelf> home = shelf_;
  return std::shared_ptr<std::string>(buffer.release(), [home](std::string* released) {
    std::unique_ptr<std::string> owned(released);
    if (const std::shared_ptr<Shelf> shelf = home.lock()) {
      std::lock_guard lock(shelf->mutex);
      if (shelf->free.size() < shelf->capacity) shelf->free.push_back(std::move(owned));
    }
  });
}

std::size_t FrameBufferPool::reused() const {
  std::lock_guard lock(shelf_->mutex);
  return shelf_->reused;
}

std::size_t FrameBufferPool::allocated() const {
  std::lock_guard lock(shelf_->mutex);
  return shelf_->allocated;
}

}  // namespace facerelay::server
