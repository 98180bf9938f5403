#include "proto/wire/rig_mesh_encoding.h"

#include <bit>
#include <stdexcept>

namespace facerelay::wire {
namespace {

void put(std::string& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFFu));
}

std::uint32_t get(std::string_view bytes, std::size_t at) {
  std::uint32_t v = 0;
  for (std::size_t i = 0; i < 4; ++i) {
    v |= static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[at + i])) << (8 * i);
  }
  return v;
}

void check_size(std::string_view bytes, const char* what) {
  if (bytes.size() % 4 != 0) {
    throw std::invalid_argument(std::string(what) + ": " + std::to_string(bytes.size()) +
                                " bytes, not a multiple of 4");
  }
}

}  // namespace

std::string float32_bytes(std::span<const float> values) {
  std::string out;
  out.reserve(4 * values.size());
  for (const float x : values) put(out, std::bit_cast<std::uint32_t>(x));
  return out;
}

std::string uint32_bytes(std::span<const std::uint32_t> values) {
  std::string out;
  out.reserve(4 * values.size());
  for (const std::uint32_t v : values) put(out, v);
  return out;
}

std::vector<float> float32_values(std::string_view bytes, const char* what) {
  check_size(bytes, what);
  std::vector<float> out(bytes.size() / 4);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = std::bit_cast<float>(get(bytes, 4 * i));
  return out;
}

std::vector<std::uint32_t> uint32_values(std::string_view bytes, const char* what) {
  check_size(bytes, what);
  std::vector<std::uint32_t> out(bytes.size() / 4);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = get(bytes, 4 * i);
  return out;
}

}  // namespace facerelay::wire
