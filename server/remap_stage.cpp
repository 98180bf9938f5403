#include "server/remap_stage.h"

#include <stdexcept>

namespace facerelay::server {

// Out of line so that the vtable has a home.
RemapStage::~RemapStage() = default;

FrameOutput RemapStage::apply_curves(std::span<const float>, std::span<float>) {
  throw std::logic_error("apply_curves: the rig has no curve drive");
}

}  // namespace facerelay::server
