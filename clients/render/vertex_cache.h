#pragma once
// FRVC vertex caches: every vertex position of every frame of an animated mesh.
//
// Layout, little-endian: the 4 bytes "FRVC", uint32 version (1), uint32 frame count,
// uint32 vertex count, float64 rate in Hz, then float32 x, y, z per vertex per frame
// (frame after frame, vertices in mesh order). A file is exactly
// 24 + 12 * frames * vertices bytes.

#include <cstdint>
#include <filesystem>
#include <vector>

#include "core/mesh.h"

namespace facerelay::render {

/// What an FRVC header says.
struct VertexCacheHeader {
  std::uint32_t version = 1;
  std::uint32_t frame_count = 0;
  std::uint32_t vertex_count = 0;
  double rate_hz = 0.0;
};

/// A whole cache in memory: frames[k] is #V by 3 (stored as float32 in the file).
struct VertexCache {
  double rate_hz = 0.0;
  std::vector<Vertices> frames;
};

/// Reads and checks the header of an FRVC file.
/// \throw IoError when the file cannot be read.
/// \throw InvalidInputError naming the file and the value when the magic is not "FRVC",
///        the version is not 1, the file is shorter than a header, or its size is not
///        24 + 12 * frames * vertices bytes.
VertexCacheHeader read_vertex_cache_header(const std::filesystem::path& path);

/// Reads frame `frame` (0-based) of an FRVC file: #V by 3, without loading the others.
/// \throw the errors of read_vertex_cache_header, and InvalidInputError when `frame` is
///        not below the frame count.
Vertices read_vertex_cache_frame(const std::filesystem::path& path, std::uint32_t frame);

/// Reads a whole FRVC file.
/// \throw the errors of read_vertex_cache_header.
VertexCache read_vertex_cache(const std::filesystem::path& path);

/// Writes `cache` as FRVC version 1 (positions rounded to float32).
/// \throw InvalidInputError when the frames do not all have the same vertex count.
/// \throw IoError when the file cannot be written.
void write_vertex_cache(const std::filesystem::path& path, const VertexCache& cache);

}  // namespace facerelay::render
