// Fuzz target: the TCP stream as the daemon reads it (server/session.cpp) and the client
// library too (clients/lib/envelope_stream.cpp): bytes in chunks of any size through a
// DelimitedDecoder, each message's first bytes through upload_prefix (the session's
// choice of size limit), each message parsed as an Envelope.
// Input: a sequence of chunks (fuzz_input.h), each appended to the decoder in turn.

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz_input.h"
#include "proto/facerelay.pb.h"
#include "proto/wire/framing.h"
#include "server/upload_prefix.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace facerelay;
  wire::DelimitedDecoder decoder(wire::DelimitedDecoderOptions{.max_message_size = 1u << 20});
  fuzz::Chunks chunks(fuzz::bytes_of(data, size));
  std::string_view chunk;
  v1::Envelope envelope;
  while (chunks.next(chunk) && !decoder.has_failed()) {
    decoder.append(chunk);
    for (;;) {
      const wire::DecodeResult result = decoder.next();
      if (result.status != wire::DecodeStatus::kMessage) break;
      server::upload_prefix(result.message.substr(0, server::kUploadPrefixSize));
      if (envelope.ParseFromArray(result.message.data(), static_cast<int>(result.message.size()))) {
        envelope.ByteSizeLong();
      }
    }
  }
  return 0;
}
