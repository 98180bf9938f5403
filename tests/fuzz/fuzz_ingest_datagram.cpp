// Fuzz target: the daemon's UDP ingest (server/ingest.h) whole: each chunk of the input is
// one datagram (a description, a marker frame or a fragment) to Ingest::datagram, which
// parses, reassembles, checks the frame against its description, sequences it and drops
// implausible markers. The first frame that reaches the sink becomes its source's
// calibrated neutral, so later frames also go through the neutral's range check.

#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string_view>

#include "fuzz_input.h"
#include "server/actor_neutrals.h"
#include "server/bad_input.h"
#include "server/ingest.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace facerelay;
  static const bool quiet = [] {
    spdlog::set_level(spdlog::level::off);
    return true;
  }();
  (void)quiet;
  server::BadInputCounters bad_input;
  server::ActorNeutrals neutrals;
  server::IngestOptions options;
  options.neutrals = &neutrals;
  server::Ingest ingest(
      bad_input,
      [&neutrals](const std::shared_ptr<const server::MarkerSample>& sample) {
        if (!neutrals.find(sample->description->source_id)) neutrals.set(sample);
      },
      options);
  fuzz::Chunks chunks(fuzz::bytes_of(data, size));
  std::string_view chunk;
  while (chunks.next(chunk)) ingest.datagram(chunk);
  v1::GetStatsResult stats;
  ingest.add_stats(stats);
  return 0;
}
