// Fuzz target: rig files (core/rig_file.h, read_rig). A file whose CRC-32 does not match
// is refused before its sections are read, so a mutated file would rarely reach the
// section parser: the input's first byte picks the framing, the rest is the payload.
//   first byte 0x00..0x7f: the payload wrapped in a valid header (format version 6, 5, 4,
//                          3 or 1 by the byte modulo 5), CRC-32 and trailer;
//   first byte 0x80..0xff: the rest is the whole file, as it is.
// The seed corpus holds a real rig's payload after a 0x00.

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "core/crc32.h"
#include "core/errors.h"
#include "core/rig_file.h"
#include "fuzz_input.h"

namespace {

void append_le(std::uint64_t value, int bytes, std::string& out) {
  for (int i = 0; i < bytes; ++i) out.push_back(static_cast<char>((value >> (8 * i)) & 0xff));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace facerelay;
  if (size == 0) return 0;
  const std::string_view payload = fuzz::bytes_of(data + 1, size - 1);
  std::string file;
  if (data[0] & 0x80) {
    file.assign(payload);
  } else {
    static constexpr std::uint32_t kVersions[] = {6, 5, 4, 3, 1};
    file = "FRRG";
    append_le(kVersions[data[0] % 5], 4, file);
    append_le(payload.size(), 8, file);
    file.append(payload);
    append_le(crc32(std::as_bytes(std::span(payload.data(), payload.size()))), 4, file);
    file += "GRRF";
  }
  try {
    read_rig(fuzz::input_file(".rig", file));
  } catch (const InvalidInputError&) {
  } catch (const IoError&) {
  }
  return 0;
}
