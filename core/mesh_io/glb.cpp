#include "core/mesh_io/glb.h"

#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>

#include "core/errors.h"

namespace facerelay::mesh_io {
namespace {

constexpr std::uint32_t kMagic = 0x46546C67;      // "glTF"
constexpr std::uint32_t kJsonChunk = 0x4E4F534A;  // "JSON"
constexpr std::uint32_t kBinChunk = 0x004E4942;   // "BIN\0"

void put_u32(std::vector<std::uint8_t>& out, std::uint32_t x) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(x >> (8 * i)));
}

std::uint32_t get_u32(const std::vector<std::uint8_t>& in, std::size_t at) {
  std::uint32_t x = 0;
  for (int i = 0; i < 4; ++i) x |= static_cast<std::uint32_t>(in[at + i]) << (8 * i);
  return x;
}

std::size_t padded(std::size_t n) { return (n + 3) / 4 * 4; }

}  // namespace

std::vector<std::uint8_t> glb_bytes(const GlbChunks& chunks) {
  const std::size_t json_length = padded(chunks.json.size());
  const std::size_t bin_length = padded(chunks.bin.size());
  const std::size_t total = 12 + 8 + json_length + (chunks.bin.empty() ? 0 : 8 + bin_length);
  if (total > std::numeric_limits<std::uint32_t>::max()) {
    throw InvalidInputError("glb_bytes: " + std::to_string(total) +
                            " bytes, more than a GLB file holds (2^32 - 1)");
  }
  std::vector<std::uint8_t> out;
  out.reserve(total);
  put_u32(out, kMagic);
  put_u32(out, 2);
  put_u32(out, static_cast<std::uint32_t>(total));
  put_u32(out, static_cast<std::uint32_t>(json_length));
  put_u32(out, kJsonChunk);
  out.insert(out.end(), chunks.json.begin(), chunks.json.end());
  out.resize(out.size() + json_length - chunks.json.size(), ' ');
  if (!chunks.bin.empty()) {
    put_u32(out, static_cast<std::uint32_t>(bin_length));
    put_u32(out, kBinChunk);
    out.insert(out.end(), chunks.bin.begin(), chunks.bin.end());
    out.resize(out.size() + bin_length - chunks.bin.size(), 0);
  }
  return out;
}

GlbChunks parse_glb(const std::vector<std::uint8_t>& bytes) {
  const auto broken = [](const std::string& what) {
    return InvalidInputError("parse_glb: " + what);
  };
  if (bytes.size() < 20) throw broken(std::to_string(bytes.size()) + " bytes, no header");
  if (get_u32(bytes, 0) != kMagic) throw broken("magic is not \"glTF\"");
  if (get_u32(bytes, 4) != 2) throw broken("version " + std::to_string(get_u32(bytes, 4)));
  if (get_u32(bytes, 8) != bytes.size()) {
    throw broken("header length " + std::to_string(get_u32(bytes, 8)) + ", file " +
                 std::to_string(bytes.size()) + " bytes");
  }
  GlbChunks chunks;
  std::size_t at = 12;
  bool is_first = true;
  while (at < bytes.size()) {
    if (bytes.size() - at < 8) throw broken("truncated chunk header at byte " + std::to_string(at));
    const std::uint32_t length = get_u32(bytes, at);
    const std::uint32_t type = get_u32(bytes, at + 4);
    at += 8;
    if (length > bytes.size() - at)
      throw broken("chunk of " + std::to_string(length) + " bytes past the end");
    if (is_first && type != kJsonChunk) throw broken("first chunk is not JSON");
    if (type == kJsonChunk && is_first) {
      chunks.json.assign(reinterpret_cast<const char*>(bytes.data() + at), length);
    } else if (type == kBinChunk && chunks.bin.empty()) {
      chunks.bin.assign(bytes.begin() + static_cast<std::ptrdiff_t>(at),
                        bytes.begin() + static_cast<std::ptrdiff_t>(at + length));
    }
    at += length;
    is_first = false;
  }
  return chunks;
}

void write_file_bytes(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw IoError("write_file_bytes: cannot open '" + path.string() + "' for writing");
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) throw IoError("write_file_bytes: cannot write '" + path.string() + "'");
}

std::vector<std::uint8_t> read_file_bytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("read_file_bytes: cannot open '" + path.string() + "'");
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                  std::istreambuf_iterator<char>());
  if (in.bad()) throw IoError("read_file_bytes: cannot read '" + path.string() + "'");
  return bytes;
}

}  // namespace facerelay::mesh_io
