#pragma once
// The calibration belongs to the actor, not to a rig: the neutral of the actor behind
// each source, taken by calibrate_actor at any time, is what every rig bound to that
// source, now or later, is calibrated on. Rebinding or re-registering a rig keeps it.

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "server/marker_sample.h"

namespace facerelay::server {

/// The actors' neutrals by source id. Thread-safe.
class ActorNeutrals {
 public:
  /// Sets (or replaces) the neutral of `neutral->description->source_id`.
  void set(std::shared_ptr<const MarkerSample> neutral);

  /// The neutral of `source_id`, or null when its actor was never calibrated.
  std::shared_ptr<const MarkerSample> find(std::uint32_t source_id) const;

  /// How many sources have a neutral.
  std::size_t size() const;

 private:
  mutable std::mutex mutex_;
  std::map<std::uint32_t, std::shared_ptr<const MarkerSample>> neutrals_;
};

}  // namespace facerelay::server
