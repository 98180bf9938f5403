#pragma once
// The key-point mesh made automatically when a layout brings none (issue 3, rig build
// input: "the markers' positions on the parameterized sphere, Delaunay, pruned to the
// face").

#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "core/marker_layout.h"
#include "core/mesh.h"

namespace facerelay {

/// A circle on the unit sphere: the points at angle `radius` from `centre`.
struct SphericalCircle {
  Eigen::Vector3d centre = Eigen::Vector3d::UnitZ();  ///< unit vector
  double radius = 0.0;                                ///< radians, in (0, π)
};

/// The circumcircle of the spherical triangle a, b, c: the circle through the three
/// corners whose centre is the unit normal of their plane, (b − a) × (c − a) normalised.
/// For a, b, c counter-clockwise seen from outside the sphere the centre lies on the
/// triangle's side and the radius is below π/2 exactly when the triangle is smaller than a
/// hemisphere (det(a, b, c) > 0); clockwise corners give the complementary circle, radius
/// above π/2.
/// \pre a, b, c are unit vectors.
/// \throw InvalidInputError naming the function when the corners are collinear (two of
///        them equal, or all three on one straight line).
SphericalCircle spherical_circumcircle(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                       const Eigen::Vector3d& c);

/// Options of spherical_delaunay.
struct SphericalDelaunayOptions {
  /// Two points closer than this angle (radians) are rejected as coincident. Default 1e-9.
  double min_angle = 1e-9;
};

/// The Delaunay triangulation of points on the unit sphere: every triangle's circumcircle
/// bounds a cap that holds no other point. For points on the sphere it is their convex hull
/// (Brown, "Voronoi diagrams from convex hulls", 1979): a plane cuts the sphere in a
/// circle, and the points beyond a face's plane are exactly those inside its circumcircle.
/// Built by the incremental beneath-beyond hull (Preparata and Hong 1977; Clarkson and Shor
/// 1989): a tetrahedron of four points far from coplanar, then each further point replaces
/// the faces it sees by a cone to their horizon. O(#P²), meant for key points (tens to a few
/// hundred). Cocircular points (four or more on one circle that is empty) get one of the
/// valid triangulations, the order of insertion deciding.
///
/// The result closes the sphere: 2 #P − 4 triangles, each counter-clockwise seen from
/// outside the hull, every edge shared by two triangles in opposite directions. When all
/// points lie in one open hemisphere the triangles that close the hull on the far side run
/// clockwise on the sphere (det(a, b, c) < 0, circumradius above π/2).
/// \param P #P by 3 unit vectors
/// \throw InvalidInputError naming the function: fewer than 4 points, a point that is not a
///        finite unit vector (|norm − 1| > 1e-6), two points closer than
///        `options.min_angle` (both indices and the angle), all points on one circle.
/// \throw SolverError when rounding makes the hull inconsistent (points nearly coincident
///        or nearly cocircular beyond what double precision resolves).
Triangles spherical_delaunay(const Vertices& P, const SphericalDelaunayOptions& options = {});

/// The mouth's markers, indices into the key points.
struct MouthMarkers {
  std::vector<int> upper_lip;
  std::vector<int> lower_lip;
  std::vector<int> corners;  ///< the two mouth corners (may be empty)
};

/// Options of automatic_key_mesh.
struct KeyMeshOptions {
  /// A triangle reached from the back of the head is dropped when its circumradius exceeds
  /// this many times the median circumradius of the triangulation (an empty cap far larger
  /// than the markers' spacing). Default 2.1: on target_a the largest triangle left at the
  /// face's edge is 1.70 times the median (ict39; 1.62 with animface41), the smallest one
  /// the back loses to this rule alone 2.59 (2.66).
  double max_circumradius_ratio = 2.1;
  /// A triangle reached from the back of the head is dropped when its fatness, area /
  /// ((3√3/4) r²) with r its circumradius (1 for an equilateral triangle, near 0 for a
  /// sliver), is below this: the thin triangles a convex hull lays along a row of markers
  /// at the edge of the face (the forehead row, the chin row). Default 0.28: on target_a the
  /// slivers dropped reach 0.23, the triangles left at the face's edge start at 0.35
  /// (animface41; 0.50 with ict39).
  double min_fatness = 0.28;
  SphericalDelaunayOptions delaunay;
};

/// The key mesh made from the markers when a layout gives none (issue 3): the spherical
/// Delaunay triangulation of the markers on the parameterized sphere (spherical_delaunay),
/// pruned to the face.
///
/// Pruning. The markers sit on the face; the rest of the head (scalp, back, neck) holds
/// none, so the hull closes the sphere there with large triangles and, where it joins the
/// face's outline, thin ones along the outermost rows of markers. Starting from the
/// triangle with the largest circumcircle (and every triangle at least a hemisphere, which
/// no key mesh can use), the triangles reached across an edge from the dropped ones are
/// dropped while they are either big (circumradius above `max_circumradius_ratio` × the
/// median) or slivers (fatness below `min_fatness`): an alpha shape (Edelsbrunner, Kirkpatrick
/// and Seidel 1983) whose alpha follows the markers' own spacing, peeled from the outside
/// only so that no hole opens inside the face.
///
/// Mouth. Like ict39's hand-made mesh, the key mesh covers the mouth and leaves the lips
/// apart to the rig's lip masks, which give each lip vertex only its own lip's (and the
/// corners') weights. What the masks need from the key mesh is that a lip vertex's triangle
/// holds markers of its own lip near it. The Delaunay triangulation of the lip contour
/// (corner, upper lip, corner, lower lip) tends to fan out of one corner (on target_a,
/// MOUTH_R joined to UL_L and LL_L, the upper lip's centre then moved by UL_L and the corner
/// only), so the triangles between the lips (all three corners lip markers or mouth
/// corners) are replaced by a strip: both lips as chains from corner to corner, sorted
/// along the arc between the corners, walked together, each triangle closed across the
/// shorter diagonal, as the hand-made mesh zigzags UL_R, LL_R, UL_C, LL_C, …. The strip is
/// used only when it tiles the same polygon (same area, counter-clockwise, edges matching
/// the neighbours), i.e. when the Delaunay triangulation holds the lip contour (it does on
/// target_a with ict39 and animface41; the contour is not forced in). On the whole of
/// alex_rom_3 → target_a with ict39 (build_weights' defaults) the strip scores 0.416 narrow
/// rel RMS and a lip-gap p95 of 3.63 mm, Delaunay's fan 0.432 and 13.4 mm, the hand-made
/// mesh 0.409 and 2.43 mm. A triangle with
/// markers of both lips and a third corner off the mouth (a nose or chin marker) is
/// dropped: both lips would share that marker's motion, which the masks cannot separate.
///
/// The result is counter-clockwise seen from outside (positive spherical area), every
/// triangle smaller than a hemisphere, every edge used at most twice in opposite
/// directions: a valid KeyMeshLocator input.
/// \param K #K by 3 key points on the unit sphere (the marker vertices' sphere positions)
/// \param mouth lip and corner markers, indices into K (empty lists: no mouth rule)
/// \throw InvalidInputError naming the function: a mouth index out of range, and what
///        spherical_delaunay throws (too few key points, coincident ones, all on one circle).
/// \throw SolverError when nothing of the face is left, and what spherical_delaunay throws.
Triangles automatic_key_mesh(const Vertices& K, const MouthMarkers& mouth,
                             const KeyMeshOptions& options = {});

/// The same with the mouth read from a layout's roles (upper_lip, lower_lip,
/// mouth_corners); K in the layout's marker order.
/// \throw InvalidInputError when K's row count is not the layout's marker count or a role
///        names an unknown marker.
Triangles automatic_key_mesh(const Vertices& K, const MarkerLayout& layout,
                             const KeyMeshOptions& options = {});

/// Key triangles as the layout's marker names (for MarkerLayout::key_triangles).
/// \throw InvalidInputError when an index is not a marker of the layout.
std::vector<std::array<std::string, 3>> key_triangle_names(const MarkerLayout& layout,
                                                           const Triangles& T);

}  // namespace facerelay
