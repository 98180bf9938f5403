#include "server/upload_prefix.h"

#include <cstdint>
#include <optional>

namespace facerelay::server {

namespace {

// Reads a varint of at most 10 bytes at `pos`; nullopt when the bytes end first, a
// value above 2^63 when it is longer (never a valid length here).
struct Varint {
  bool is_complete = false;
  bool is_malformed = false;
  std::uint64_t value = 0;
};

Varint read_varint(std::string_view bytes, std::size_t& pos) {
  Varint v;
  for (std::size_t i = 0; i < 10; ++i) {
    if (pos >= bytes.size()) return v;
    const auto byte = static_cast<unsigned char>(bytes[pos++]);
    v.value |= static_cast<std::uint64_t>(byte & 0x7fu) << (7 * i);
    if ((byte & 0x80u) == 0) {
      v.is_complete = true;
      return v;
    }
  }
  v.is_malformed = true;
  return v;
}

}  // namespace

UploadPrefix upload_prefix(std::string_view head) {
  std::size_t pos = 0;
  const auto tag = [&](unsigned char expected) -> std::optional<bool> {
    if (pos >= head.size()) return std::nullopt;
    if (static_cast<unsigned char>(head[pos]) != expected) return false;
    ++pos;
    return true;
  };
  // Envelope.request (field 2, length-delimited) and its length.
  const std::optional<bool> request = tag(0x12);
  if (!request) return UploadPrefix::kNeedMore;
  if (!*request) return UploadPrefix::kNotUpload;
  Varint length = read_varint(head, pos);
  if (length.is_malformed) return UploadPrefix::kNotUpload;
  if (!length.is_complete) return UploadPrefix::kNeedMore;
  // Request.request_id (field 1, varint), optional.
  std::optional<bool> id = tag(0x08);
  if (!id) return UploadPrefix::kNeedMore;
  if (*id) {
    const Varint value = read_varint(head, pos);
    if (value.is_malformed) return UploadPrefix::kNotUpload;
    if (!value.is_complete) return UploadPrefix::kNeedMore;
  }
  // Request.register_rig (field 2, length-delimited).
  const std::optional<bool> register_rig = tag(0x12);
  if (!register_rig) return UploadPrefix::kNeedMore;
  if (!*register_rig) return UploadPrefix::kNotUpload;
  length = read_varint(head, pos);
  if (length.is_malformed) return UploadPrefix::kNotUpload;
  if (!length.is_complete) return UploadPrefix::kNeedMore;
  // RegisterRigRequest.name (field 1, length-delimited), optional.
  const std::optional<bool> name = tag(0x0a);
  if (!name) return UploadPrefix::kNeedMore;
  if (*name) {
    const Varint size = read_varint(head, pos);
    if (size.is_malformed || (size.is_complete && size.value > kMaxUploadNameSize)) {
      return UploadPrefix::kNotUpload;
    }
    if (!size.is_complete) return UploadPrefix::kNeedMore;
    if (head.size() - pos < size.value) return UploadPrefix::kNeedMore;
    pos += static_cast<std::size_t>(size.value);
  }
  // RegisterRigRequest.upload (field 3, length-delimited).
  const std::optional<bool> upload = tag(0x1a);
  if (!upload) return UploadPrefix::kNeedMore;
  return *upload ? UploadPrefix::kUpload : UploadPrefix::kNotUpload;
}

}  // namespace facerelay::server
