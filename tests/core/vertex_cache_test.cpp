// FRVC vertex caches: the documented layout byte by byte, round trips through the whole-
// cache and the streaming writers, and the files a reader must refuse.

#include "core/vertex_cache.h"

#include <gtest/gtest.h>

#include <bit>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/errors.h"
#include "test_files.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

using test::read_bytes;
using test::TempFile;
using test::write_bytes;

/// The little-endian number of `n` bytes at `at`.
std::uint64_t number_at(const std::string& bytes, std::size_t at, int n) {
  std::uint64_t v = 0;
  for (int i = 0; i < n; ++i)
    v |= static_cast<std::uint64_t>(static_cast<unsigned char>(bytes[at + i])) << (8 * i);
  return v;
}

/// Three frames of four vertices, every value exact in float32.
VertexCache small_cache() {
  VertexCache cache;
  cache.rate_hz = 59.94;
  for (int f = 0; f < 3; ++f) {
    Vertices V(4, 3);
    for (int v = 0; v < 4; ++v) V.row(v) << f + 0.25 * v, -1.5 * v, 100.0 + f;
    cache.frames.push_back(V);
  }
  return cache;
}

TEST(VertexCache, RoundTripWholeAndOneFrame) {
  const VertexCache cache = small_cache();
  TempFile file("round.frvc");
  write_vertex_cache(file.path(), cache);
  EXPECT_EQ(fs::file_size(file.path()), 24u + 12u * 3u * 4u);
  EXPECT_EQ(read_bytes(file.path()).substr(0, 4), "FRVC");

  const VertexCacheHeader h = read_vertex_cache_header(file.path());
  EXPECT_EQ(h.version, 1u);
  EXPECT_EQ(h.frame_count, 3u);
  EXPECT_EQ(h.vertex_count, 4u);
  EXPECT_EQ(h.rate_hz, 59.94);

  const VertexCache back = read_vertex_cache(file.path());
  EXPECT_EQ(back.rate_hz, 59.94);
  ASSERT_EQ(back.frames.size(), 3u);
  for (int f = 0; f < 3; ++f) {
    // The values are exact in float32.
    EXPECT_EQ(back.frames[f], cache.frames[f]) << "frame " << f;
  }
  EXPECT_EQ(read_vertex_cache_frame(file.path(), 2), cache.frames[2]);
  EXPECT_THROW(read_vertex_cache_frame(file.path(), 3), InvalidInputError);
}

TEST(VertexCache, RejectsBadMagicVersionAndSize) {
  TempFile good("good.frvc");
  write_vertex_cache(good.path(), small_cache());
  const std::string bytes = read_bytes(good.path());
  TempFile bad("bad.frvc");

  const auto message = [&](const std::string& content) -> std::string {
    write_bytes(bad.path(), content);
    try {
      read_vertex_cache(bad.path());
    } catch (const InvalidInputError& e) {
      return e.what();
    }
    return "(no error)";
  };
  std::string magic = bytes;
  magic[0] = 'X';
  EXPECT_NE(message(magic).find("FRVC"), std::string::npos) << message(magic);
  std::string version = bytes;
  version[4] = 2;
  EXPECT_NE(message(version).find("version 2"), std::string::npos) << message(version);
  const std::string truncated = bytes.substr(0, bytes.size() - 1);
  EXPECT_NE(message(truncated).find("needs 168"), std::string::npos) << message(truncated);
  EXPECT_NE(message(bytes + "x").find("169 bytes"), std::string::npos);
  EXPECT_NE(message("FRVC").find("fewer than the 24"), std::string::npos);
  EXPECT_THROW(read_vertex_cache(fs::path("/nonexistent-dir/x.frvc")), IoError);

  VertexCache ragged = small_cache();
  ragged.frames[1].conservativeResize(3, 3);
  EXPECT_THROW(write_vertex_cache(bad.path(), ragged), InvalidInputError);
}

TEST(VertexCache, BytesAreTheDocumentedLayout) {
  const VertexCache cache = small_cache();
  TempFile file("layout.frvc");
  write_vertex_cache(file.path(), cache);
  const std::string bytes = read_bytes(file.path());
  const std::uint32_t V = 4, F = 3;
  ASSERT_EQ(bytes.size(), 24u + 12u * V * F);
  EXPECT_EQ(bytes.substr(0, 4), "FRVC");
  EXPECT_EQ(number_at(bytes, 4, 4), 1u);
  EXPECT_EQ(number_at(bytes, 8, 4), F);
  EXPECT_EQ(number_at(bytes, 12, 4), V);
  EXPECT_EQ(std::bit_cast<double>(number_at(bytes, 16, 8)), 59.94);
  for (std::uint32_t f = 0; f < F; ++f) {
    for (std::uint32_t v = 0; v < V; ++v) {
      for (std::uint32_t c = 0; c < 3; ++c) {
        const std::size_t at = 24 + 4 * (3 * (V * f + v) + c);
        EXPECT_EQ(std::bit_cast<float>(static_cast<std::uint32_t>(number_at(bytes, at, 4))),
                  static_cast<float>(cache.frames[f](v, c)))
            << f << " " << v << " " << c;
      }
    }
  }
}

TEST(VertexCacheWriter, StreamsFramesAndPatchesTheHeaderAtClose) {
  const VertexCache cache = small_cache();
  TempFile file("stream.frvc");
  {
    VertexCacheWriter writer(file.path(), 4);
    std::vector<float> xyz(12);
    for (const Vertices& V : cache.frames) {
      for (int v = 0; v < 4; ++v)
        for (int c = 0; c < 3; ++c) xyz[3 * v + c] = static_cast<float>(V(v, c));
      writer.append(xyz);
    }
    EXPECT_EQ(writer.frame_count(), 3u);
    EXPECT_FALSE(fs::exists(file.path()));  // in place at close only
    writer.close(30.0);
  }
  const VertexCacheHeader h = read_vertex_cache_header(file.path());
  EXPECT_EQ(h.frame_count, 3u);
  EXPECT_EQ(h.vertex_count, 4u);
  EXPECT_EQ(h.rate_hz, 30.0);
  const VertexCache back = read_vertex_cache(file.path());
  ASSERT_EQ(back.frames.size(), 3u);
  for (int f = 0; f < 3; ++f) EXPECT_EQ(back.frames[f], cache.frames[f]) << "frame " << f;
}

TEST(VertexCacheWriter, UnclosedWriterLeavesTheOldFileAndWrongFramesAreRefused) {
  TempFile file("unclosed.frvc");
  write_vertex_cache(file.path(), small_cache());
  const std::string before = read_bytes(file.path());
  {
    VertexCacheWriter writer(file.path(), 4);
    writer.append(std::vector<float>(12, 1.0f));
    EXPECT_THROW(writer.append(std::vector<float>(11, 1.0f)), InvalidInputError);
  }
  EXPECT_EQ(read_bytes(file.path()), before);
  EXPECT_EQ(read_vertex_cache_header(file.path()).frame_count, 3u);
  for (const auto& entry : fs::directory_iterator(file.path().parent_path())) {
    const std::string name = entry.path().filename().string();
    EXPECT_FALSE(name.rfind(file.path().filename().string() + ".", 0) == 0 &&
                 entry.path().extension() == ".tmp")
        << name;
  }
  EXPECT_THROW(VertexCacheWriter(fs::path("/nonexistent-dir/x.frvc"), 4), IoError);
}

TEST(VertexCache, EmptyCacheRoundTrips) {
  TempFile file("empty.frvc");
  write_vertex_cache(file.path(), VertexCache{});
  EXPECT_EQ(fs::file_size(file.path()), 24u);
  const VertexCacheHeader h = read_vertex_cache_header(file.path());
  EXPECT_EQ(h.frame_count, 0u);
  EXPECT_EQ(h.vertex_count, 0u);
  EXPECT_TRUE(read_vertex_cache(file.path()).frames.empty());
}

}  // namespace
}  // namespace facerelay
