#include "clients/render/vertex_cache.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
#include <fstream>
#include <string>

#include "core/errors.h"

namespace facerelay::render {

namespace {

constexpr std::array<char, 4> kMagic{'F', 'R', 'V', 'C'};
constexpr std::uint32_t kVersion = 1;
constexpr std::uintmax_t kHeaderBytes = 24;
constexpr std::uintmax_t kVertexBytes = 12;

/// The little-endian bytes of a number, from or to the host's order.
template <typename T>
T from_little_endian(const char* bytes) {
  std::array<char, sizeof(T)> b;
  std::memcpy(b.data(), bytes, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) std::reverse(b.begin(), b.end());
  T value;
  std::memcpy(&value, b.data(), sizeof(T));
  return value;
}

template <typename T>
void append_little_endian(std::string& out, T value) {
  std::array<char, sizeof(T)> b;
  std::memcpy(b.data(), &value, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) std::reverse(b.begin(), b.end());
  out.append(b.data(), b.size());
}

std::ifstream open_for_reading(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("read_vertex_cache: cannot open '" + path.string() + "'");
  return in;
}

void read_exactly(std::ifstream& in, char* out, std::size_t bytes,
                  const std::filesystem::path& path) {
  if (!in.read(out, static_cast<std::streamsize>(bytes))) {
    throw IoError("read_vertex_cache: cannot read '" + path.string() + "'");
  }
}

Vertices decode_frame(const std::string& bytes, std::uint32_t vertex_count) {
  Vertices V(vertex_count, 3);
  for (std::uint32_t v = 0; v < vertex_count; ++v) {
    for (int k = 0; k < 3; ++k) {
      V(v, k) = from_little_endian<float>(bytes.data() + (v * 3 + k) * 4);
    }
  }
  return V;
}

}  // namespace

VertexCacheHeader read_vertex_cache_header(const std::filesystem::path& path) {
  std::ifstream in = open_for_reading(path);
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throw IoError("read_vertex_cache: cannot size '" + path.string() + "': " + ec.message());
  if (size < kHeaderBytes) {
    throw InvalidInputError("read_vertex_cache: '" + path.string() + "' has " +
                            std::to_string(size) + " bytes, fewer than the 24 of an FRVC header");
  }
  std::array<char, kHeaderBytes> header;
  read_exactly(in, header.data(), header.size(), path);
  if (!std::equal(kMagic.begin(), kMagic.end(), header.begin())) {
    throw InvalidInputError("read_vertex_cache: '" + path.string() + "' does not start with " +
                            "FRVC (got '" + std::string(header.data(), 4) + "')");
  }
  VertexCacheHeader h;
  h.version = from_little_endian<std::uint32_t>(header.data() + 4);
  h.frame_count = from_little_endian<std::uint32_t>(header.data() + 8);
  h.vertex_count = from_little_endian<std::uint32_t>(header.data() + 12);
  h.rate_hz = from_little_endian<double>(header.data() + 16);
  if (h.version != kVersion) {
    throw InvalidInputError("read_vertex_cache: '" + path.string() + "' has FRVC version " +
                            std::to_string(h.version) + " (only version 1 is known)");
  }
  const std::uintmax_t expected =
      kHeaderBytes + kVertexBytes * static_cast<std::uintmax_t>(h.frame_count) * h.vertex_count;
  if (size != expected) {
    throw InvalidInputError(
        "read_vertex_cache: '" + path.string() + "' has " + std::to_string(size) +
        " bytes but its header (" + std::to_string(h.frame_count) + " frames of " +
        std::to_string(h.vertex_count) + " vertices) needs " + std::to_string(expected));
  }
  return h;
}

Vertices read_vertex_cache_frame(const std::filesystem::path& path, std::uint32_t frame) {
  const VertexCacheHeader h = read_vertex_cache_header(path);
  if (frame >= h.frame_count) {
    throw InvalidInputError("read_vertex_cache_frame: frame " + std::to_string(frame) + " of '" +
                            path.string() + "', which has " + std::to_string(h.frame_count) +
                            " frames");
  }
  std::ifstream in = open_for_reading(path);
  const std::uintmax_t frame_bytes = kVertexBytes * h.vertex_count;
  in.seekg(static_cast<std::streamoff>(kHeaderBytes + frame_bytes * frame));
  std::string bytes(frame_bytes, '\0');
  read_exactly(in, bytes.data(), bytes.size(), path);
  return decode_frame(bytes, h.vertex_count);
}

VertexCache read_vertex_cache(const std::filesystem::path& path) {
  const VertexCacheHeader h = read_vertex_cache_header(path);
  std::ifstream in = open_for_reading(path);
  in.seekg(static_cast<std::streamoff>(kHeaderBytes));
  VertexCache cache;
  cache.rate_hz = h.rate_hz;
  cache.frames.reserve(h.frame_count);
  std::string bytes(kVertexBytes * h.vertex_count, '\0');
  for (std::uint32_t f = 0; f < h.frame_count; ++f) {
    read_exactly(in, bytes.data(), bytes.size(), path);
    cache.frames.push_back(decode_frame(bytes, h.vertex_count));
  }
  return cache;
}

void write_vertex_cache(const std::filesystem::path& path, const VertexCache& cache) {
  const auto vertex_count =
      static_cast<std::uint32_t>(cache.frames.empty() ? 0 : cache.frames.front().rows());
  for (std::size_t f = 0; f < cache.frames.size(); ++f) {
    if (static_cast<std::uint32_t>(cache.frames[f].rows()) != vertex_count) {
      throw InvalidInputError("write_vertex_cache: frame " + std::to_string(f) + " has " +
                              std::to_string(cache.frames[f].rows()) + " vertices, frame 0 has " +
                              std::to_string(vertex_count) + " ('" + path.string() + "')");
    }
  }
  std::string out(kMagic.data(), kMagic.size());
  append_little_endian<std::uint32_t>(out, kVersion);
  append_little_endian<std::uint32_t>(out, static_cast<std::uint32_t>(cache.frames.size()));
  append_little_endian<std::uint32_t>(out, vertex_count);
  append_little_endian<double>(out, cache.rate_hz);
  out.reserve(out.size() + kVertexBytes * vertex_count * cache.frames.size());
  for (const Vertices& V : cache.frames) {
    for (Eigen::Index v = 0; v < V.rows(); ++v) {
      for (int k = 0; k < 3; ++k) append_little_endian<float>(out, static_cast<float>(V(v, k)));
    }
  }
  std::ofstream file(path, std::ios::binary);
  if (!file || !file.write(out.data(), static_cast<std::streamsize>(out.size())) || !file.flush()) {
    throw IoError("write_vertex_cache: cannot write '" + path.string() + "'");
  }
}

}  // namespace facerelay::render
