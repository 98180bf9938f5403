// Inputs the fuzz targets (tests/fuzz/) found to break a wire decoder, each kept as a
// test. Some break only as undefined behaviour: those fail under scripts/sanitize.sh's
// UndefinedBehaviorSanitizer build (and in the fuzz build), and pass silently otherwise.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <gtest/gtest.h>

#include "proto/facerelay.pb.h"
#include "proto/wire/marker_packing.h"
#include "proto/wire/vertex_encoding.h"

namespace facerelay {
namespace {

// fuzz_marker_frame, the empty input: a MarkerFrame of zero markers has empty positions,
// and decode_float32 passed their null data() to memcpy (undefined even for 0 bytes).
TEST(WireFuzzRegression, AFrameOfNoMarkersUnpacks) {
  const v1::MarkerFrame frame;
  EXPECT_EQ(wire::unpack_markers(frame, std::span<float>(), std::span<std::uint8_t>()),
            wire::UnpackStatus::kOk);
}

TEST(WireFuzzRegression, EmptyFloat32PayloadsEncodeAndDecode) {
  wire::decode_float32(std::span<const std::byte>(), std::span<float>());
  wire::encode_float32(std::span<const float>(), std::span<std::byte>());
  std::vector<float> positions;
  EXPECT_NO_THROW(wire::decode_float32({}, positions));
}

}  // namespace
}  // namespace facerelay
