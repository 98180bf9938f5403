// Fuzz target: marker layout JSON, read_marker_layout (core/marker_layout.h). The core readers take
// a path: the input is written to a file of this process's own (fuzz_input.h) and read back.
// InvalidInputError and IoError are the documented refusals; anything else escaping is a finding.

#include <cstddef>
#include <cstdint>

#include "core/errors.h"
#include "core/marker_layout.h"
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace facerelay;
  try {
    read_marker_layout(fuzz::input_file(".json", fuzz::bytes_of(data, size)));
  } catch (const InvalidInputError&) {
  } catch (const IoError&) {
  }
  return 0;
}
