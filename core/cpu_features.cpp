#include "core/cpu_features.h"

namespace facerelay {

#if FACERELAY_HAS_AVX2_PATH
bool cpu_has_avx2_fma() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
bool cpu_has_f16c() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("f16c");
}
#else
bool cpu_has_avx2_fma() { return false; }
bool cpu_has_f16c() { return false; }
#endif

}  // namespace facerelay
