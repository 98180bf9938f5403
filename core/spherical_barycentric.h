#pragma once
// Step 2 of the method (Yao et al. 2009): spherical barycentric coordinates of the target's
// vertices in the key-point mesh, once both live on the unit sphere. Also the pieces the
// transition band (eq. (5)) needs: a robust point-in-spherical-triangle test, a spatial
// search over the key triangles and the nearest feature of the key mesh's boundary.
//
// All points are unit vectors (positions on the unit sphere); angles and distances are in
// radians of arc.

#include <Eigen/Core>
#include <array>
#include <optional>
#include <span>
#include <vector>

#include "core/mesh.h"

namespace facerelay {

/// Signed area (spherical excess) of the spherical triangle a, b, c on the unit sphere, by
/// Van Oosterom and Strackee's formula with the triple product taken in difference form:
///
///   E = 2 atan2(a · ((b − a) × (c − a)), 1 + a·b + b·c + c·a).
///
/// The differences are exact or nearly so for close points, so the numerator keeps full
/// relative accuracy on tiny triangles (1e-4 rad edges: ~1e-15), where the plain triple
/// product a · (b × c) loses about eight digits and Girard's angle sum fails outright. On
/// needle-thin triangles the result is as accurate as the problem allows (relative error
/// ~ 1e-16 / width, the sensitivity of the area to a one-ulp move of a corner).
/// Positive when a, b, c run counter-clockwise seen from outside the sphere, negative when
/// clockwise, in (−2π, 2π).
/// \pre a, b, c are unit vectors.
double spherical_triangle_area(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                               const Eigen::Vector3d& c);

/// Eq. (4): the spherical barycentric coordinates of p in the triangle a, b, c,
///
///   c_i = e_i / (e_1 + e_2 + e_3),  e_1 = E(p, b, c), e_2 = E(a, p, c), e_3 = E(a, b, p),
///
/// with E the signed spherical_triangle_area. They sum to one, are all non-negative exactly
/// when p lies in the triangle, and a corner gets exactly (1, 0, 0) and its permutations.
/// Note that on the sphere the coordinates of a point on an edge depend on the opposite
/// corner: the arc midpoint of a, b gets c_a = c_b only when c is as far from a as from b.
/// \pre a, b, c, p are unit vectors; a, b, c span a non-degenerate triangle.
/// \throw InvalidInputError naming the function when e_1 + e_2 + e_3 is zero or not finite.
Eigen::Vector3d spherical_barycentric(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                      const Eigen::Vector3d& b, const Eigen::Vector3d& c);

/// The side of the great circle through a then b on which p lies: +1 left (the triangle
/// a, b, p runs counter-clockwise seen from outside), −1 right. The determinant
/// p · ((a − p) × (b − p)) = det(a, b, p) is evaluated in difference form, always with the
/// lexicographically smaller endpoint first, so that the arc a→b and the arc b→a give exactly
/// opposite answers. A zero determinant (p exactly on the great circle, or p == a or b) is
/// broken by symbolic perturbation: p is moved by ε u + ε² v + ε³ w for three fixed generic
/// directions u, v, w, and the sign of the first non-zero term decides. The answer is 0 only
/// when a and b are parallel (a degenerate arc).
int spherical_orientation(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                          const Eigen::Vector3d& p);

/// Whether p lies in the counter-clockwise spherical triangle a, b, c: spherical_orientation
/// of p is +1 for all three edges. Because every edge is decided by spherical_orientation,
/// in a consistently oriented triangulation every point lies in exactly one triangle,
/// including points exactly on a shared edge or exactly on a vertex (half-open rule given
/// by the perturbation), and no point falls in a gap.
/// \pre a, b, c counter-clockwise (positive area) and smaller than a hemisphere.
bool spherical_triangle_contains(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                 const Eigen::Vector3d& c, const Eigen::Vector3d& p);

/// The angle between two unit vectors, atan2(|p × q|, p · q), accurate at every angle
/// (unlike acos(p · q) near 0 and π).
double angular_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& q);

/// Where a point lies in the key mesh.
struct KeyMeshLocation {
  int triangle = -1;            ///< index into the key mesh's triangles
  Eigen::Vector3d barycentric;  ///< eq. (4) coordinates for the triangle's corners, in
                                ///< corner order, each >= 0, summing to one
};

/// The feature of the key mesh's boundary nearest to a point: an edge arc (two corners) or a
/// corner (one), with the weights of the nearest point on it.
struct BoundaryFeature {
  /// Key-point indices: {a, b} for an edge, {a, -1} for a corner.
  std::array<int, 2> corners{-1, -1};
  /// Weights of the nearest point for corners[0] and corners[1] (each >= 0, summing to one;
  /// {1, 0} for a corner). For an edge, the nearest point q of the arc expressed in the
  /// spherical barycentric coordinates of the key triangle that owns the edge (its third
  /// coordinate is zero), so that they continue the coordinates inside the key mesh.
  std::array<double, 2> weights{1.0, 0.0};
  int triangle = -1;      ///< the key triangle that owns the edge, or one at the corner
  double distance = 0.0;  ///< angular distance from the point to the feature, radians
  Eigen::Vector3d nearest = Eigen::Vector3d::Zero();  ///< the nearest point, unit vector

  bool is_corner() const { return corners[1] < 0; }
};

/// Options of KeyMeshLocator.
struct KeyMeshLocatorOptions {
  /// Cells along each edge of each cube-map face; 0 picks round(sqrt(#T)) clamped to
  /// [2, 32], i.e. about six cells per key triangle.
  int grid_resolution = 0;
};

/// A spatial search over a key-point mesh on the unit sphere, built once, queried for every
/// target vertex. The sphere is cut into the 6 · n² cells of a cube map (the gnomonic
/// projection onto the faces of a cube, whose cell edges are great-circle arcs); each cell
/// lists the key triangles whose bounding cap meets the cell's bounding cap. `locate` tests
/// only the triangles of the query's cell. Building costs O(#T · 6n²) cap tests.
///
/// The boundary of the key mesh (edges used by one triangle only) is kept for
/// `nearest_feature`, which scans it: O(#boundary edges) per query, about 2 sqrt(#T).
class KeyMeshLocator {
 public:
  /// \param K #K by 3 key points, unit vectors (the markers on the sphere)
  /// \param T #T by 3 key triangles, indices into K, counter-clockwise seen from outside
  /// \pre the triangles form an oriented surface: no two triangles overlap and every edge is
  ///      shared by at most two triangles, which use it in opposite directions.
  /// \throw InvalidInputError naming the constructor and the offending row: a key point that
  ///        is not a finite unit vector (|norm − 1| > 1e-6), a triangle index out of range, a
  ///        triangle with a repeated corner, zero or negative area (clockwise, folded), or at
  ///        least a hemisphere, a directed edge used twice (overlapping or inconsistently
  ///        oriented triangles).
  KeyMeshLocator(const Vertices& K, const Triangles& T, const KeyMeshLocatorOptions& options = {});

  /// The key triangle containing p and p's eq. (4) coordinates in it (slightly negative
  /// rounding clamped to zero and renormalised); empty when p lies outside the key mesh.
  /// Every point of the key mesh, shared edges and vertices included, lies in exactly one
  /// triangle (spherical_triangle_contains).
  /// \pre p is a unit vector.
  std::optional<KeyMeshLocation> locate(const Eigen::Vector3d& p) const;

  /// The boundary edge arc or boundary corner of the key mesh nearest to p in angular
  /// (geodesic) distance. An edge when the nearest point of its arc lies strictly between
  /// its corners, otherwise the nearer corner. Meant for points outside the key mesh; for a
  /// point inside it gives the nearest boundary feature all the same. Empty when the key mesh
  /// has no boundary (it closes the sphere).
  /// \pre p is a unit vector.
  std::optional<BoundaryFeature> nearest_feature(const Eigen::Vector3d& p) const;

  /// The key triangles `locate` tests for p (those listed in p's cell).
  std::span<const int> candidates(const Eigen::Vector3d& p) const;

  const Vertices& key_points() const { return K_; }
  const Triangles& triangles() const { return T_; }
  /// Boundary edges {a, b, triangle}: the arc a→b (in the triangle's winding) and its owner.
  const std::vector<std::array<int, 3>>& boundary_edges() const { return boundary_; }
  /// Mean angle of the key mesh's edges (each undirected edge counted once), radians.
  double mean_edge_angle() const { return mean_edge_angle_; }
  int grid_resolution() const { return n_; }

 private:
  int cell_of(const Eigen::Vector3d& p) const;

  Vertices K_;
  Triangles T_;
  std::vector<std::array<int, 3>> boundary_;
  double mean_edge_angle_ = 0.0;
  int n_ = 0;
  std::vector<int> cell_offsets_;    ///< 6 n² + 1 offsets into cell_triangles_
  std::vector<int> cell_triangles_;  ///< triangle indices, cell after cell
};

}  // namespace facerelay
