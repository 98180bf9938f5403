// The kernels that apply CompiledWeights (weight_matrix.h) to a frame: a portable path and,
// on x86, an AVX2 + FMA path chosen at run time. Internal to core: CompiledWeights builds
// the KernelView and calls them.
#pragma once

#include <cstddef>
#include <cstdint>

#include "core/cpu_features.h"
#include "core/weight_matrix.h"

namespace facerelay::weight_kernels {

inline constexpr std::uint32_t kLanes = 8;     // vertices per compute slice
inline constexpr std::uint32_t kMaxGroup = 4;  // slices per group (3 accumulators each)

/// Raw pointers into a CompiledWeights, for the kernels below.
struct KernelView {
  std::uint32_t rows;
  const float* rest;
  const CompiledWeights::Run* runs;
  std::size_t run_count;
  std::size_t group_count;
  const std::uint32_t* slice_first;
  const std::uint8_t* slice_lanes;
  const std::uint8_t* group_size;
  const std::uint32_t* group_begin;
  const std::uint16_t* slice_key;
  const float* slice_weight;
  const float* slice_rest;
  const std::uint32_t* copy_source;
  const float* copy_rest;
};

/// out (3 × rows floats) = the compiled weights applied to the key motions `m`.
void apply_generic(const KernelView& k, const float* m, float* out);
#if FACERELAY_HAS_AVX2_PATH
/// The same with AVX2 + FMA; only where the CPU has them (cpu_features.h).
void apply_avx2(const KernelView& k, const float* m, float* out);
#endif

}  // namespace facerelay::weight_kernels
