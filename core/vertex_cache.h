#pragma once
// FRVC vertex caches: every vertex position of every frame of an animated mesh. Written
// by `facerelay-rig apply` and `facerelay-sub --frvc`, read by `facerelay-render --cache`.
//
// Layout, version 1. Every number is little-endian, IEEE 754 for the floating-point ones,
// with no padding; F frames of V vertices:
//
//   byte    size      type         field
//   0       4         char[4]      magic "FRVC" (0x46 0x52 0x56 0x43)
//   4       4         uint32       format version: 1
//   8       4         uint32       F, the frame count
//   12      4         uint32       V, the vertex count of every frame
//   16      8         float64      the frame rate in Hz (0 when the writer did not know it)
//   24      12·V·F    float32[]    the positions: frame after frame; in a frame the vertices
//                                  in the mesh's order; each vertex x, y, z
//
// so coordinate c (0 x, 1 y, 2 z) of vertex v in frame f is the float32 at byte
// 24 + 4·(3·(V·f + v) + c), and a file is exactly 24 + 12·V·F bytes (nothing follows the
// last frame). Positions are in the unit and axes of the mesh the frames deform (for a
// rig's output, Rig::units; the ICT kit's rigs: cm, +Y up, +Z forward); the file does not
// record them. Frames are in time order at the header's rate; a frame the writer had no
// new positions for repeats the previous one (facerelay-rig apply holds the last output
// over lost frames).

#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "core/atomic_file.h"
#include "core/mesh.h"

namespace facerelay {

/// What an FRVC header says.
struct VertexCacheHeader {
  std::uint32_t version = 1;
  std::uint32_t frame_count = 0;   ///< F
  std::uint32_t vertex_count = 0;  ///< V
  double rate_hz = 0.0;
};

/// A whole cache in memory: frames[f] is #V by 3 (float32 in the file).
struct VertexCache {
  double rate_hz = 0.0;
  std::vector<Vertices> frames;
};

/// Reads and checks the header of an FRVC file.
/// \throw IoError naming the file when it cannot be opened or read.
/// \throw InvalidInputError naming the file and the value when it is shorter than a
///        header, the magic is not "FRVC", the version is not 1, or its size is not
///        24 + 12·V·F bytes (a truncated file: "needs N").
VertexCacheHeader read_vertex_cache_header(const std::filesystem::path& path);

/// Reads frame `frame` (0-based) of an FRVC file, #V by 3, without reading the others.
/// \throw the errors of read_vertex_cache_header, and InvalidInputError when `frame` is
///        not below the frame count.
Vertices read_vertex_cache_frame(const std::filesystem::path& path, std::uint32_t frame);

/// Reads a whole FRVC file. \throw the errors of read_vertex_cache_header.
VertexCache read_vertex_cache(const std::filesystem::path& path);

/// Writes `cache` as an FRVC file (positions rounded to float32), atomically.
/// \throw InvalidInputError when the frames do not all have the same vertex count.
/// \throw IoError naming the file when it cannot be written.
void write_vertex_cache(const std::filesystem::path& path, const VertexCache& cache);

/// Writes an FRVC file frame by frame, holding no frame: the header goes first with a
/// frame count of 0, each frame is appended as it comes, and close() writes the frame
/// count and the rate into the header and puts the file in place atomically (AtomicFile:
/// a reader never sees a cache that is half written, and a writer destroyed before
/// close() leaves no file and `path` as it was).
class VertexCacheWriter {
 public:
  /// Starts the cache beside `path` (the folder must exist).
  /// \throw IoError naming the file when it cannot be created.
  VertexCacheWriter(const std::filesystem::path& path, std::uint32_t vertex_count);

  /// Appends one frame: x, y, z per vertex, 3·V floats.
  /// \throw InvalidInputError when `xyz` is not 3·V floats or the cache holds 2³² − 1
  ///        frames already. \throw IoError when the write fails.
  void append(std::span<const float> xyz);

  /// Writes the frame count and `rate_hz` into the header and commits the file.
  /// \throw IoError when it cannot be written (the file is then not in place).
  void close(double rate_hz);

  std::uint32_t frame_count() const { return frame_count_; }
  std::uint32_t vertex_count() const { return vertex_count_; }
  const std::filesystem::path& path() const { return file_.path(); }

 private:
  AtomicFile file_;
  std::uint32_t vertex_count_;
  std::uint32_t frame_count_ = 0;
  std::vector<std::byte> buffer_;  ///< a frame's bytes, on hosts that are not little-endian
};

}  // namespace facerelay
