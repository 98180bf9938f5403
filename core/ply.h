#pragma once
// PLY writing for inspection pictures: positions, optional per-vertex colours, faces.

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>

#include "core/drawable_mesh.h"
#include "core/mesh.h"

namespace facerelay {

/// #V by 3 per-vertex colours, 8-bit RGB.
using VertexColours = Eigen::Matrix<std::uint8_t, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// Writes `mesh` as binary little-endian PLY with float positions and, when `colours`
/// has one row per vertex, uchar red/green/blue properties.
/// \throw InvalidInputError when `colours` is non-empty and its row count differs from
///        the vertex count, or a face has more than 255 corners (a uchar count).
/// \throw IoError when the file cannot be written.
void write_ply(const std::filesystem::path& path, const PolygonMesh& mesh,
               const VertexColours& colours = VertexColours());

/// Reads a PLY written by write_ply (binary little-endian or ASCII; vertex x, y, z and
/// optional red, green, blue; faces as a list property). Used by tests and tools that
/// check inspection output. Other elements and properties are skipped. `colours`, when
/// given, receives #V by 3 colours or an empty matrix when the file has none.
/// `attributes`, when given, receives per-vertex normals from vertex nx ny nz (normalized)
/// and corner UVs from a face list `texcoord` (2 per corner, MeshLab's) or else from
/// vertex s t (or u v, texture_u texture_v); PLY names no materials (no parts).
/// \throw IoError when the file cannot be read.
/// \throw InvalidInputError naming the file when the header or data is malformed, a face
///        has fewer than three corners or an index is out of range.
PolygonMesh read_ply(const std::filesystem::path& path, VertexColours* colours = nullptr,
                     MeshAttributes* attributes = nullptr);

/// Maps a scalar in [lo, hi] to a perceptual blue–yellow colour ramp (viridis-like);
/// values outside are clamped. NaN, and any value when `hi <= lo`, give the low end.
/// The ramp is linear in sRGB between five viridis samples, so its luminance rises
/// monotonically with `value`.
Eigen::Matrix<std::uint8_t, 1, 3> colour_ramp(double value, double lo = 0.0, double hi = 1.0);

}  // namespace facerelay
