#pragma once
// What the CPU the process runs on can do, for the kernels that pick an instruction set
// at run time (CompiledWeights, ExampleCorrection).

namespace facerelay {

/// True when the CPU has AVX2 and FMA (x86-64, checked once per call with the compiler's
/// cpu-supports builtins); false on other architectures.
bool cpu_has_avx2_fma();

}  // namespace facerelay
