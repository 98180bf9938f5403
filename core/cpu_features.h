#pragma once
// What the CPU the process runs on can do, for the kernels that pick an instruction set
// at run time (CompiledWeights, ExampleCorrection).
//
// FACERELAY_HAS_AVX2_PATH is 1 where those kernels compile an AVX2 + FMA path (x86 with
// GCC or Clang: functions with __attribute__((target("avx2,fma"))), intrinsics from
// <immintrin.h>, included here), 0 elsewhere.

#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define FACERELAY_HAS_AVX2_PATH 1
#else
#define FACERELAY_HAS_AVX2_PATH 0
#endif

namespace facerelay {

/// True when the CPU has AVX2 and FMA (x86-64, checked once per call with the compiler's
/// cpu-supports builtins); false on other architectures.
bool cpu_has_avx2_fma();

/// True when the CPU has F16C (half-precision conversions; x86-64), false elsewhere.
bool cpu_has_f16c();

}  // namespace facerelay
