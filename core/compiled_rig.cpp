#include "core/compiled_rig.h"

#include <utility>

#include "core/errors.h"

namespace facerelay {

namespace {

std::shared_ptr<const Rig> not_null(std::shared_ptr<const Rig> rig) {
  if (!rig) throw InvalidInputError("CompiledRig: the rig is null");
  return rig;
}

}  // namespace

CompiledRig::CompiledRig(std::shared_ptr<const Rig> rig)
    : rig_(not_null(std::move(rig))), weights_(rig_->W, rig_->rest) {}

}  // namespace facerelay
