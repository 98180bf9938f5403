// Fuzz targets vertex_float32 and vertex_delta_int16: the client library's vertex decoder
// (clients/lib/client.h, decode_vertices) for one encoding, FACERELAY_FUZZ_VERTEX_ENCODING
// (a v1::VertexEncoding value, set by tests/fuzz/CMakeLists.txt). The input is a
// serialized VertexFrame; its encoding is forced to that one, and the rest pose has the
// frame's stated vertex count (up to 2^16) or, past that, one vertex, as a subscriber's
// rest pose may disagree with a frame.

#include <cstddef>
#include <cstdint>
#include <vector>

#include "clients/lib/client.h"
#include "clients/lib/errors.h"
#include "proto/facerelay.pb.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace facerelay;
  v1::VertexFrame frame;
  if (!frame.ParseFromArray(data, static_cast<int>(size))) return 0;
  frame.set_encoding(v1::FACERELAY_FUZZ_VERTEX_ENCODING);
  const std::size_t rest_vertices = frame.vertex_count() <= (1u << 16) ? frame.vertex_count() : 1;
  const std::vector<float> rest(3 * rest_vertices, 1.0f);
  std::vector<float> positions;
  try {
    client::decode_vertices(frame, rest, positions);
  } catch (const client::ProtocolError&) {
    // A frame that does not decode: the documented refusal.
  }
  return 0;
}
