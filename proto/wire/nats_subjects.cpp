#include "proto/wire/nats_subjects.h"

namespace facerelay::wire {

namespace {

bool is_plain(unsigned char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
         c == '-';
}

}  // namespace

std::string nats_subject_token(std::string_view name) {
  static constexpr char kHex[] = "0123456789ABCDEF";
  std::string token;
  token.reserve(name.size());
  for (const char ch : name) {
    const auto c = static_cast<unsigned char>(ch);
    if (is_plain(c)) {
      token.push_back(ch);
    } else {
      token.push_back('~');
      token.push_back(kHex[c >> 4]);
      token.push_back(kHex[c & 0x0f]);
    }
  }
  return token;
}

std::string nats_markers_subject(std::uint32_t source_id) {
  return "facerelay.v1.source." + std::to_string(source_id) + ".markers";
}

std::string nats_node_control_subject(std::string_view node) {
  return "facerelay.v1.node." + nats_subject_token(node) + ".control";
}

std::string_view nats_encoding_token(v1::VertexEncoding encoding) {
  switch (encoding) {
    case v1::VERTEX_ENCODING_DELTA_INT16:
      return "int16";
    case v1::VERTEX_ENCODING_DRIVE:
      return "drive";
    default:
      return "float32";
  }
}

std::optional<v1::VertexEncoding> nats_encoding_of(std::string_view token) {
  if (token == "float32") return v1::VERTEX_ENCODING_FLOAT32;
  if (token == "int16") return v1::VERTEX_ENCODING_DELTA_INT16;
  if (token == "drive") return v1::VERTEX_ENCODING_DRIVE;
  return std::nullopt;
}

std::string nats_rig_frames_subject(std::string_view rig_name, v1::VertexEncoding encoding) {
  return "facerelay.v1.rig." + nats_subject_token(rig_name) + ".frames." +
         std::string(nats_encoding_token(encoding));
}

}  // namespace facerelay::wire
