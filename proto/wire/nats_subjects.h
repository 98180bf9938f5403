#pragma once
// The NATS subjects of protocol version 1 (README "NATS", proto/facerelay.proto): pure
// string functions shared by the daemon (server/nats_bus.h) and the clients
// (clients/lib/nats_client.h), so both name a subject the same way.
//
//   facerelay.v1.source.<source_id>.markers          Envelope{stream_description} and
//                                                    Envelope{marker_frame}
//   facerelay.v1.rig.<rig token>.frames.<encoding>   Envelope{vertex_frame}; encoding
//                                                    float32, int16 or drive
//   facerelay.v1.control                             request: Envelope{request},
//                                                    reply: Envelope{reply}; in a
//                                                    cluster, queue group "facerelay"
//   facerelay.v1.node.<node token>.control           the same, one node's own answers
//
// A NATS subject token may not hold '.', '*', '>' or white space; a rig's name may hold
// anything. The rig token is the name with every byte outside [A-Za-z0-9_-] written as
// '~' and two upper-case hex digits ("head a.1" -> "head~20a~2E1"): one token per name,
// and two names never share one.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "proto/facerelay.pb.h"

namespace facerelay::wire {

/// The control subject, request/reply.
inline constexpr std::string_view kNatsControlSubject = "facerelay.v1.control";

/// The queue group of the cluster's nodes on kNatsControlSubject: one answer per request.
inline constexpr std::string_view kNatsControlQueueGroup = "facerelay";

/// "facerelay.v1.node.<nats_subject_token(node)>.control".
std::string nats_node_control_subject(std::string_view node);

/// `name` as one subject token (see above).
std::string nats_subject_token(std::string_view name);

/// "facerelay.v1.source.<source_id>.markers".
std::string nats_markers_subject(std::uint32_t source_id);

/// The subject token of an encoding: "float32", "int16" or "drive";
/// VERTEX_ENCODING_UNSPECIFIED is float32's.
std::string_view nats_encoding_token(v1::VertexEncoding encoding);

/// The encoding a token names (nats_encoding_token's inverse), nothing for another.
std::optional<v1::VertexEncoding> nats_encoding_of(std::string_view token);

/// "facerelay.v1.rig.<nats_subject_token(rig_name)>.frames.<nats_encoding_token>".
std::string nats_rig_frames_subject(std::string_view rig_name, v1::VertexEncoding encoding);

}  // namespace facerelay::wire
