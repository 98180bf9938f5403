#include "server/actor_neutrals.h"

#include <utility>

namespace facerelay::server {

void ActorNeutrals::set(std::shared_ptr<const MarkerSample> neutral) {
  const std::uint32_t source_id = neutral->description->source_id;
  std::lock_guard lock(mutex_);
  neutrals_[source_id] = std::move(neutral);
}

std::shared_ptr<const MarkerSample> ActorNeutrals::find(std::uint32_t source_id) const {
  std::lock_guard lock(mutex_);
  const auto found = neutrals_.find(source_id);
  return found == neutrals_.end() ? nullptr : found->second;
}

std::size_t ActorNeutrals::size() const {
  std::lock_guard lock(mutex_);
  return neutrals_.size();
}

}  // namespace facerelay::server
