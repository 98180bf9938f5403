#include "server/remap_stage.h"

namespace facerelay::server {

// Out of line so that the vtable has a home.
RemapStage::~RemapStage() = default;

}  // namespace facerelay::server
