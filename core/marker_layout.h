#pragma once
// Marker layouts (ict39.json, animface41.json): which vertex of the target topology
// each marker sits on, and the roles some markers play.

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace facerelay {

struct LayoutMarker {
  std::string name;
  int vertex = -1;  ///< index into the mesh the layout was made for
};

/// A marker layout. Roles name markers; `key_triangles` (optional) is the key mesh,
/// each triangle three marker names, counter-clockwise seen from outside the face.
struct MarkerLayout {
  std::string name;                 ///< "layout"
  std::string topology;             ///< free text: which mesh the vertices index
  std::string units;                ///< "cm", "mm" or "m"
  std::vector<LayoutMarker> markers;
  std::vector<std::array<std::string, 3>> key_triangles;  ///< empty when none given
  std::vector<std::string> rigid;          ///< head-stable markers
  std::array<std::string, 2> mouth_corners;  ///< {right, left} as the file lists them
  std::vector<std::string> upper_lip;
  std::vector<std::string> lower_lip;

  /// Index into `markers` of the named marker, or -1.
  int marker_index(const std::string& name) const;
  /// The key triangles as marker indices (into `markers`).
  std::vector<std::array<int, 3>> key_triangle_indices() const;
  /// Marker indices of a role list.
  std::vector<int> indices(const std::vector<std::string>& names) const;
  /// Throws InvalidInputError when a marker's vertex is negative or not below
  /// `vertex_count`, or a role names an unknown marker.
  void check(std::size_t vertex_count) const;
};

/// Reads a layout file.
/// \throw IoError when it cannot be read.
/// \throw InvalidInputError naming the file and the field: bad JSON, a marker without
///        name or vertex, duplicate marker names, a key triangle or role naming an
///        unknown marker, mouth_corners not of size two.
MarkerLayout read_marker_layout(const std::filesystem::path& path);

/// Writes a layout file (same schema; key_triangles omitted when empty).
void write_marker_layout(const std::filesystem::path& path, const MarkerLayout& layout);

}  // namespace facerelay
