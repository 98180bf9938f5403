#include "core/cpu_features.h"

#if FACERELAY_HAS_AVX2_PATH
#include <cpuid.h>
#endif

namespace facerelay {

#if FACERELAY_HAS_AVX2_PATH
bool cpu_has_avx2_fma() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
bool cpu_has_f16c() {
  // CPUID leaf 1, ECX bit 29: clang 14's __builtin_cpu_supports does not know "f16c".
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  return __get_cpuid(1, &eax, &ebx, &ecx, &edx) != 0 && (ecx & bit_F16C) != 0;
}
#else
bool cpu_has_avx2_fma() { return false; }
bool cpu_has_f16c() { return false; }
#endif

}  // namespace facerelay
