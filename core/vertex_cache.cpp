#include "core/vertex_cache.h"

#include <array>
#include <bit>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>

#include "core/errors.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

constexpr std::array<char, 4> kMagic{'F', 'R', 'V', 'C'};
constexpr std::uint32_t kVersion = 1;
constexpr std::size_t kHeaderBytes = 24;
constexpr std::size_t kVertexBytes = 12;

std::uint64_t little_endian(const std::byte* bytes, int n) {
  std::uint64_t v = 0;
  for (int i = 0; i < n; ++i) v |= static_cast<std::uint64_t>(bytes[i]) << (8 * i);
  return v;
}

void put_little_endian(std::byte* out, std::uint64_t v, int n) {
  for (int i = 0; i < n; ++i) out[i] = static_cast<std::byte>((v >> (8 * i)) & 0xFFu);
}

std::array<std::byte, kHeaderBytes> encode_header(const VertexCacheHeader& h) {
  std::array<std::byte, kHeaderBytes> bytes{};
  std::memcpy(bytes.data(), kMagic.data(), kMagic.size());
  put_little_endian(bytes.data() + 4, h.version, 4);
  put_little_endian(bytes.data() + 8, h.frame_count, 4);
  put_little_endian(bytes.data() + 12, h.vertex_count, 4);
  put_little_endian(bytes.data() + 16, std::bit_cast<std::uint64_t>(h.rate_hz), 8);
  return bytes;
}

/// An open FRVC file whose header checked out.
struct OpenCache {
  std::ifstream in;
  VertexCacheHeader header;
};

void read_exactly(std::ifstream& in, std::byte* out, std::size_t n, const fs::path& path) {
  if (!in.read(reinterpret_cast<char*>(out), static_cast<std::streamsize>(n))) {
    throw IoError("read_vertex_cache: cannot read '" + path.string() + "'");
  }
}

OpenCache open_cache(const fs::path& path) {
  OpenCache c{std::ifstream(path, std::ios::binary), {}};
  if (!c.in) throw IoError("read_vertex_cache: cannot open '" + path.string() + "'");
  std::error_code ec;
  const std::uintmax_t size = fs::file_size(path, ec);
  if (ec) throw IoError("read_vertex_cache: cannot size '" + path.string() + "': " + ec.message());
  if (size < kHeaderBytes) {
    throw InvalidInputError("read_vertex_cache: '" + path.string() + "' has " +
                            std::to_string(size) + " bytes, fewer than the 24 of an FRVC header");
  }
  std::array<std::byte, kHeaderBytes> bytes;
  read_exactly(c.in, bytes.data(), bytes.size(), path);
  if (std::memcmp(bytes.data(), kMagic.data(), kMagic.size()) != 0) {
    throw InvalidInputError("read_vertex_cache: '" + path.string() +
                            "' does not start with FRVC (got '" +
                            std::string(reinterpret_cast<const char*>(bytes.data()), 4) + "')");
  }
  VertexCacheHeader& h = c.header;
  h.version = static_cast<std::uint32_t>(little_endian(bytes.data() + 4, 4));
  h.frame_count = static_cast<std::uint32_t>(little_endian(bytes.data() + 8, 4));
  h.vertex_count = static_cast<std::uint32_t>(little_endian(bytes.data() + 12, 4));
  h.rate_hz = std::bit_cast<double>(little_endian(bytes.data() + 16, 8));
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
  return c;
}

/// Reads the next frame of `c` into a #V by 3 matrix.
Vertices read_frame(OpenCache& c, std::vector<std::byte>& bytes, const fs::path& path) {
  const std::uint32_t n = c.header.vertex_count;
  bytes.resize(kVertexBytes * n);
  read_exactly(c.in, bytes.data(), bytes.size(), path);
  Vertices V(n, 3);
  for (std::uint32_t v = 0; v < n; ++v) {
    for (int k = 0; k < 3; ++k) {
      V(v, k) = std::bit_cast<float>(
          static_cast<std::uint32_t>(little_endian(bytes.data() + 4 * (3 * v + k), 4)));
    }
  }
  return V;
}

}  // namespace

VertexCacheHeader read_vertex_cache_header(const fs::path& path) { return open_cache(path).header; }

Vertices read_vertex_cache_frame(const fs::path& path, std::uint32_t frame) {
  OpenCache c = open_cache(path);
  if (frame >= c.header.frame_count) {
    throw InvalidInputError("read_vertex_cache_frame: frame " + std::to_string(frame) + " of '" +
                            path.string() + "', which has " + std::to_string(c.header.frame_count) +
                            " frames");
  }
  c.in.seekg(static_cast<std::streamoff>(
      kHeaderBytes + kVertexBytes * std::uint64_t{c.header.vertex_count} * frame));
  std::vector<std::byte> bytes;
  return read_frame(c, bytes, path);
}

VertexCache read_vertex_cache(const fs::path& path) {
  OpenCache c = open_cache(path);
  VertexCache cache;
  cache.rate_hz = c.header.rate_hz;
  cache.frames.reserve(c.header.frame_count);
  std::vector<std::byte> bytes;
  for (std::uint32_t f = 0; f < c.header.frame_count; ++f)
    cache.frames.push_back(read_frame(c, bytes, path));
  return cache;
}

void write_vertex_cache(const fs::path& path, const VertexCache& cache) {
  const auto vertex_count =
      static_cast<std::uint32_t>(cache.frames.empty() ? 0 : cache.frames.front().rows());
  for (std::size_t f = 0; f < cache.frames.size(); ++f) {
    if (static_cast<std::uint32_t>(cache.frames[f].rows()) != vertex_count) {
      throw InvalidInputError("write_vertex_cache: frame " + std::to_string(f) + " has " +
                              std::to_string(cache.frames[f].rows()) + " vertices, frame 0 has " +
                              std::to_string(vertex_count) + " ('" + path.string() + "')");
    }
  }
  VertexCacheWriter writer(path, vertex_count);
  std::vector<float> xyz(3 * std::size_t{vertex_count});
  for (const Vertices& V : cache.frames) {
    for (Eigen::Index v = 0; v < V.rows(); ++v) {
      for (int k = 0; k < 3; ++k)
        xyz[static_cast<std::size_t>(3 * v + k)] = static_cast<float>(V(v, k));
    }
    writer.append(xyz);
  }
  writer.close(cache.rate_hz);
}

VertexCacheWriter::VertexCacheWriter(const fs::path& path, std::uint32_t vertex_count)
    : file_(path), vertex_count_(vertex_count) {
  VertexCacheHeader header;
  header.vertex_count = vertex_count;
  file_.write(encode_header(header));
}

void VertexCacheWriter::append(std::span<const float> xyz) {
  if (xyz.size() != 3 * std::size_t{vertex_count_}) {
    throw InvalidInputError("VertexCacheWriter: '" + path().string() + "': a frame of " +
                            std::to_string(xyz.size()) + " floats, the cache has " +
                            std::to_string(vertex_count_) + " vertices (" +
                            std::to_string(3 * std::size_t{vertex_count_}) + " floats)");
  }
  if (frame_count_ == std::numeric_limits<std::uint32_t>::max()) {
    throw InvalidInputError("VertexCacheWriter: '" + path().string() +
                            "' holds the most frames a header can count");
  }
  if constexpr (std::endian::native == std::endian::little) {
    file_.write(std::as_bytes(xyz));
  } else {
    buffer_.resize(4 * xyz.size());
    for (std::size_t i = 0; i < xyz.size(); ++i)
      put_little_endian(buffer_.data() + 4 * i, std::bit_cast<std::uint32_t>(xyz[i]), 4);
    file_.write(buffer_);
  }
  ++frame_count_;
}

void VertexCacheWriter::close(double rate_hz) {
  VertexCacheHeader header;
  header.frame_count = frame_count_;
  header.vertex_count = vertex_count_;
  header.rate_hz = rate_hz;
  file_.write_at(0, encode_header(header));
  file_.commit();
}

}  // namespace facerelay
