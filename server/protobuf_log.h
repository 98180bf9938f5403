#pragma once
// protobuf's own log lines, through spdlog and at a rate limit. The protobuf library logs
// some refusals itself, before the parse returns false: a proto3 string field whose bytes
// are not UTF-8 prints "String field 'facerelay.v1.Hello.client_name' contains invalid
// UTF-8 data when parsing a protocol buffer. ..." to stderr, one line per message, past
// the daemon's rate limits. The message itself is refused and counted by whoever parsed
// it (malformed_envelope, malformed_datagram); these lines go to the daemon's log instead,
// a burst of 5 and then one a second, and the next line logged says how many were held
// back. A fatal one (protobuf aborts after it) is always logged.
//
// Why the fields stay `string` rather than `bytes` (the same bytes on the wire, and
// protobuf would then stay quiet): the UTF-8 check at the parse is what lets every user
// of a name trust it as text, the log lines, the metrics labels (`client="..."`, which
// Prometheus' text format wants in UTF-8) and the viewer, where protobufjs decodes a
// string as UTF-8 and a `bytes` field would be a Uint8Array. The check stays; only its
// line is limited.

#include <cstdint>

namespace facerelay::server {

/// Installs the handler, process-wide (protobuf has one handler); idempotent. Call it
/// before threads parse messages: facerelayd's main does, beside choosing spdlog's sink
/// (a Server in a test or another program leaves protobuf's logging as that program set it).
void route_protobuf_log();

/// Lines handed to the handler and lines it held back, since the start. Thread-safe.
struct ProtobufLogCounts {
  std::uint64_t lines = 0;
  std::uint64_t suppressed = 0;
};
ProtobufLogCounts protobuf_log_counts();

}  // namespace facerelay::server
