#pragma once
// The polygon mesh every file format and every step of the method reads.

#include <Eigen/Core>
#include <cstddef>
#include <span>
#include <vector>

namespace facerelay {

/// #V by 3 vertex positions, row-major so that one vertex is three contiguous doubles
/// (the order of the input file, which is also the order of every output buffer).
using Vertices = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// #F by 3 triangle corner indices into a Vertices matrix.
using Triangles = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// A mesh of polygons of any size (triangles, quads, n-gons), possibly in several
/// connected parts, possibly with no faces at all (a vertex-only expression shape).
/// Faces are stored flat: face f has the corners
/// `corners[offsets[f]] … corners[offsets[f + 1] - 1]`, in the file's winding.
struct PolygonMesh {
  Vertices V;                   ///< #V by 3 positions
  std::vector<int> corners;     ///< all faces' vertex indices, face after face
  std::vector<int> offsets{0};  ///< #F + 1 start offsets into `corners`

  std::size_t vertex_count() const { return static_cast<std::size_t>(V.rows()); }
  std::size_t face_count() const { return offsets.size() - 1; }
  /// The corners of face f, in order.
  std::span<const int> face(std::size_t f) const {
    return {corners.data() + offsets[f], static_cast<std::size_t>(offsets[f + 1] - offsets[f])};
  }
  /// Appends a face with the given corners (at least three).
  void add_face(std::span<const int> face_corners) {
    corners.insert(corners.end(), face_corners.begin(), face_corners.end());
    offsets.push_back(static_cast<int>(corners.size()));
  }
};

}  // namespace facerelay
