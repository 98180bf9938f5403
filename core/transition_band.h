#pragma once
// Step 3 of the method (Yao et al. 2009), eq. (5): the transition band. Target vertices
// inside the key mesh follow their key triangle's corners by eq. (4); vertices outside it
// but within d_ext of it follow the nearest boundary edge or corner with a weight falling
// linearly to zero at d_ext; vertices farther out do not move.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "core/mesh.h"
#include "core/spherical_barycentric.h"

namespace facerelay {

/// The vertex classes of the paper, plus the vertices the key points do not move.
enum class VertexClass : std::uint8_t {
  inside,       ///< in a key triangle: three corners, eq. (4) weights summing to one
  band_edge,    ///< outside, nearest to a boundary edge arc: its two corners
  band_corner,  ///< outside, nearest to a boundary corner: that one key point
  unmoved,      ///< outside, at least d_ext from the key mesh: no key point moves it
};

/// How a band_edge vertex shares its weight between the edge's two corners.
enum class BandEdgeWeights : std::uint8_t {
  /// The vertex's nearest point q on the edge arc, in the spherical barycentric coordinates
  /// of the key triangle that owns the edge (q's third coordinate is zero). The weights join
  /// those inside the key mesh continuously at the edge, and those of band_corner vertices
  /// at the ends of the edge's stretch of band.
  arc_projection,
  /// The paper read literally: the vertex's own eq. (4) coordinates in the owner triangle,
  /// the negative one (the opposite corner's) dropped, the other two clamped at zero and
  /// renormalised. Equal to arc_projection on the edge itself, but it jumps where the band
  /// changes from edge to corner.
  dropped_negative,
};

/// Options of the transition band.
struct TransitionBandOptions {
  /// d_ext, the band's width: the angular distance (radians on the unit sphere) from the key
  /// mesh's boundary beyond which vertices do not move. 0 (the default) means
  /// `width_in_key_edges` times the key mesh's mean edge angle.
  double width = 0.0;
  /// d_ext as a multiple of the mean key edge angle, used when `width` is 0. Default 1: the
  /// band is about one key triangle deep, so motion fades out over the ring of target
  /// vertices a key triangle beyond the outermost markers.
  double width_in_key_edges = 1.0;
  BandEdgeWeights edge_weights = BandEdgeWeights::arc_projection;  ///< see BandEdgeWeights
};

/// One key point's share in a vertex's motion.
struct KeyWeight {
  int key = -1;  ///< index of the key point (row of the key mesh's K)
  double weight = 0.0;
};

/// How one target vertex follows the key points.
struct BandWeights {
  VertexClass vertex_class = VertexClass::unmoved;
  int count = 0;                    ///< how many of `keys` are used: 3, 2, 1 or 0
  std::array<KeyWeight, 3> keys{};  ///< the first `count` entries hold the weights
  double distance = 0.0;            ///< d: angular distance to the key mesh (0 inside), radians

  /// Sum of the weights: 1 inside, (d_ext − d) / d_ext in the band, 0 when unmoved.
  double total_weight() const;
};

/// The width d_ext that `options` gives for the key mesh of `locator`, radians.
/// \throw InvalidInputError naming the function and the value when `width` or
///        `width_in_key_edges` is negative or not finite, or the result is zero.
double transition_band_width(const KeyMeshLocator& locator, const TransitionBandOptions& options);

/// Eq. (4) and (5): the weights of one point P on the unit sphere (a target vertex after the
/// spherical parameterization) for the key mesh of `locator`:
/// - inside the key mesh: its triangle's corners with eq. (4) coordinates;
/// - outside, at angular distance d < d_ext from the nearest feature of the boundary
///   (KeyMeshLocator::nearest_feature: an edge arc or a corner; d is the geodesic distance
///   on the sphere from P to the nearest point of the key mesh, which lies on its
///   boundary): that feature's corners with its weights scaled by (d_ext − d) / d_ext;
/// - otherwise unmoved (also when the key mesh closes the sphere and P is outside, which
///   cannot happen for a unit vector).
/// \param width d_ext in radians, > 0 (transition_band_width)
BandWeights transition_band_weights(const Eigen::Vector3d& P, const KeyMeshLocator& locator,
                                    double width,
                                    BandEdgeWeights edge_weights = BandEdgeWeights::arc_projection);

/// Eq. (4) and (5) for every vertex: the weights of #V by 3 points on the unit sphere.
/// \param P #V by 3 unit vectors (the target mesh's spherical parameterization)
/// \throw InvalidInputError naming the function and the row when a row of P is not a finite
///        unit vector (|norm − 1| > 1e-6); as transition_band_width for bad options.
std::vector<BandWeights> transition_band(const Vertices& P, const KeyMeshLocator& locator,
                                         const TransitionBandOptions& options = {});

}  // namespace facerelay
