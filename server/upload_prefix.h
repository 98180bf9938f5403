#pragma once
// Whether the first bytes of a serialized `Envelope` show a register_rig upload, so that
// a session can allow such a message the large `max_upload_size` while every other
// message stays under the small `max_message_size` (options.h), deciding before the
// message's bytes are buffered.
//
// An upload is `Envelope{request: {request_id?, register_rig: {name?, upload: ...}}}`
// serialized in field-number order, as every protobuf library writes it: tag 0x12 and
// a length, optionally tag 0x08 and a varint, tag 0x12 and a length, optionally tag
// 0x0a, a length and at most `kMaxUploadNameSize` name bytes, then tag 0x1a.

#include <cstddef>
#include <string_view>

namespace facerelay::server {

/// What the first bytes of an Envelope say.
enum class UploadPrefix {
  kUpload,     ///< a register_rig upload
  kNotUpload,  ///< anything else (or fields in another order, or a name too long)
  kNeedMore,   ///< the bytes end before it can be told
};

/// The longest rig name the check reads past.
inline constexpr std::size_t kMaxUploadNameSize = 1024;

/// The prefix of at most this many bytes always decides (never kNeedMore).
inline constexpr std::size_t kUploadPrefixSize = 32 + kMaxUploadNameSize;

/// Classifies `envelope_head`, the first bytes of an Envelope's serialization (without
/// its length prefix). Pure; any bytes are safe.
UploadPrefix upload_prefix(std::string_view envelope_head);

}  // namespace facerelay::server
