#pragma once
// A rig with its weights compiled: the read-only data every frame of the rig reads (the
// rig's W, rest and correction, and the CompiledWeights made from them), built once and
// shared by every RigKernel of that rig. A daemon with the same rig registered for several
// actors keeps one copy and streams one set of kernel bytes through the caches, not one
// per registration; each RigKernel keeps only its own scratch.

#include <memory>

#include "core/rig.h"
#include "core/weight_matrix.h"

namespace facerelay {

class CompiledRig {
 public:
  /// Compiles the rig's W for its rest positions (CompiledWeights).
  /// \throw InvalidInputError when the rig is null or its W does not fit its rest.
  explicit CompiledRig(std::shared_ptr<const Rig> rig);

  const Rig& rig() const { return *rig_; }
  const std::shared_ptr<const Rig>& shared_rig() const { return rig_; }
  const CompiledWeights& weights() const { return weights_; }

 private:
  std::shared_ptr<const Rig> rig_;
  CompiledWeights weights_;
};

}  // namespace facerelay
