// Fuzz target: a Live Link Face datagram (proto/wire/live_link_face_packet.h). The input
// is one UDP datagram; a datagram that decodes is encoded again and must decode to the
// same packet (the encoder writes exactly what the decoder reads).

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <span>
#include <string>

#include "proto/wire/live_link_face_packet.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace facerelay::wire;
  LiveLinkFacePacket packet;
  if (decode_live_link_face(std::span(data, size), packet) != LiveLinkFaceStatus::kOk) return 0;
  std::string again;
  encode_live_link_face(packet, again);
  if (again.size() != size || std::memcmp(again.data(), data, size) != 0) std::abort();
  return 0;
}
