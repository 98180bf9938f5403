#include "core/rig_kernel.h"

#include <string>
#include <utility>

#include "core/errors.h"

namespace facerelay {

namespace {

std::shared_ptr<const CompiledRig> compile(std::shared_ptr<const Rig> rig) {
  if (!rig) throw InvalidInputError("RigKernel: the rig is null");
  return std::make_shared<const CompiledRig>(std::move(rig));
}

}  // namespace

RigKernel::RigKernel(std::shared_ptr<const Rig> rig) : RigKernel(compile(std::move(rig))) {}

RigKernel::RigKernel(std::shared_ptr<const CompiledRig> compiled) : compiled_(std::move(compiled)) {
  if (!compiled_) throw InvalidInputError("RigKernel: the compiled rig is null");
  correction_z_.assign(compiled_->rig().correction.rank, 0.0f);
}

void RigKernel::apply(std::span<const float> motion, std::span<float> out) {
  if (!compiled_) throw InvalidInputError("RigKernel::apply: no rig");
  const Rig& rig = compiled_->rig();
  if (motion.size() != 3 * rig.marker_count() || out.size() != rig.rest.size()) {
    throw InvalidInputError("RigKernel::apply: " + std::to_string(motion.size()) +
                            " motion floats and an output of " + std::to_string(out.size()) +
                            " floats for rig '" + rig.name + "' of " +
                            std::to_string(rig.marker_count()) + " markers and " +
                            std::to_string(rig.vertex_count) + " vertices (want 3 per each)");
  }
  compiled_->weights().apply(motion, out);
  rig.correction.apply(motion, correction_z_, out);
}

}  // namespace facerelay
