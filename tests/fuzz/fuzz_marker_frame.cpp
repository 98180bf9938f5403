// Fuzz target: a MarkerFrame's markers (proto/wire/marker_packing.h). The input is a
// serialized MarkerFrame; its markers are unpacked for the count it states (up to 4,096,
// more than any layout) and for a count one off, as a receiver with a description would.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "proto/facerelay.pb.h"
#include "proto/wire/marker_packing.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace facerelay;
  v1::MarkerFrame frame;
  if (!frame.ParseFromArray(data, static_cast<int>(size))) return 0;
  const std::size_t stated = std::min<std::size_t>(frame.marker_count(), 4096);
  for (const std::size_t count : {stated, stated + 1}) {
    std::vector<float> positions(3 * count);
    std::vector<std::uint8_t> is_valid(count);
    wire::unpack_markers(frame, positions, is_valid);
  }
  return 0;
}
