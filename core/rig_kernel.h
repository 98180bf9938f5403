#pragma once
// The last step of a rig's frame, on its own: the retargeted key-point motions m1 of one
// frame turned into the rig's #V vertex positions,
//
//     out = rest + W · m1          (CompiledWeights, compiled once from the rig's W and rest)
//     out += U · (Q · m1)          (the rig's example correction; nothing when it has none)
//
// Remapper applies every frame through it, and so does the client library's DriveApplier
// on the motions a VERTEX_ENCODING_DRIVE frame carries: one function, so the two give the
// same bytes on the same machine (KernelIsa::best picks the same path for the same CPU).

#include <cstddef>
#include <memory>
#include <span>
#include <vector>

#include "core/compiled_rig.h"
#include "core/rig.h"

namespace facerelay {

class RigKernel {
 public:
  /// An empty kernel, for a member assigned later; apply() needs a rig.
  RigKernel() = default;
  /// Compiles the rig's W for its rest positions (a CompiledRig of its own).
  /// \throw InvalidInputError when the rig is null or its W does not fit its rest.
  explicit RigKernel(std::shared_ptr<const Rig> rig);
  /// Shares a compiled rig with every other kernel of it: the same bytes out as a kernel
  /// compiled on its own.
  /// \throw InvalidInputError when `compiled` is null.
  explicit RigKernel(std::shared_ptr<const CompiledRig> compiled);

  /// #K, the motions apply() takes (3 floats each).
  std::size_t marker_count() const { return compiled_ ? compiled_->rig().marker_count() : 0; }
  /// #V, the vertices apply() writes (3 floats each).
  std::size_t vertex_count() const { return compiled_ ? compiled_->rig().vertex_count : 0; }
  /// The compiled rig, shared; null for an empty kernel.
  const std::shared_ptr<const CompiledRig>& compiled() const { return compiled_; }

  /// Writes rest + W · m1 + U · (Q · m1) into `out`. No allocation; deterministic.
  /// \param motion 3·#K floats, x y z per key point, in the rig's unit, all finite
  /// \param out    3·#V floats, x y z per vertex
  /// \throw InvalidInputError when a size is wrong or the kernel is empty.
  void apply(std::span<const float> motion, std::span<float> out);

 private:
  std::shared_ptr<const CompiledRig> compiled_;
  std::vector<float> correction_z_;  ///< the correction's rank: z = Q · m1 (scratch)
};

}  // namespace facerelay
