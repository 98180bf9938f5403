#pragma once
// The binary glTF container (glTF 2.0 specification, section 4.4 "GLB File Format
// Specification"): a 12-byte header, a JSON chunk and an optional BIN chunk, every
// chunk padded to 4 bytes. Pure bytes in and out; what the JSON says is rig_gltf's.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace facerelay::mesh_io {

/// The two chunks of a GLB file.
struct GlbChunks {
  std::string json;               ///< the JSON chunk (UTF-8), trailing padding spaces kept
  std::vector<std::uint8_t> bin;  ///< the BIN chunk, trailing padding zeros kept; may be empty
};

/// The GLB file of `chunks`: header (magic "glTF", version 2, total length), the JSON
/// chunk padded with spaces and the BIN chunk (when not empty) padded with zeros to a
/// multiple of 4 bytes.
/// \throw InvalidInputError naming glb_bytes when the file would exceed 2^32 − 1 bytes.
std::vector<std::uint8_t> glb_bytes(const GlbChunks& chunks);

/// The chunks of a GLB file.
/// \throw InvalidInputError naming parse_glb and the broken field: a wrong magic or
///        version, a length that disagrees with the data, a first chunk that is not JSON.
GlbChunks parse_glb(const std::vector<std::uint8_t>& bytes);

/// Writes `bytes` to `path` (replacing it).
/// \throw IoError naming the path when it cannot be written.
void write_file_bytes(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes);

/// The bytes of `path`.
/// \throw IoError naming the path when it cannot be read.
std::vector<std::uint8_t> read_file_bytes(const std::filesystem::path& path);

}  // namespace facerelay::mesh_io
