// Fuzz target: UDP reassembly (proto/wire/fragmentation.h). Each chunk of the input is one
// datagram; a Fragment goes to the Reassembler (time advancing 1 ms per datagram, so
// expiry runs too) and a completed message is parsed as a Datagram, as Ingest does.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz_input.h"
#include "proto/facerelay.pb.h"
#include "proto/wire/fragmentation.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace facerelay;
  wire::Reassembler reassembler;
  fuzz::Chunks chunks(fuzz::bytes_of(data, size));
  std::string_view chunk;
  std::string message;
  v1::Datagram datagram;
  std::chrono::nanoseconds now(0);
  while (chunks.next(chunk)) {
    now += std::chrono::milliseconds(1);
    if (!datagram.ParseFromArray(chunk.data(), static_cast<int>(chunk.size()))) continue;
    if (datagram.content_case() != v1::Datagram::kFragment) continue;
    if (reassembler.add(datagram.fragment(), now, message) == wire::FragmentStatus::kCompleted) {
      v1::Datagram whole;
      whole.ParseFromString(message);
    }
    reassembler.buffered_bytes();
  }
  reassembler.expire(now + std::chrono::seconds(1));
  return 0;
}
