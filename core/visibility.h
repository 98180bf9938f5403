#pragma once
// Which vertices of a mesh can be seen from outside it: the test that tells a head's
// outer skin from the sockets that close its mouth and eyes from inside (issue 12's
// automatic surface preparation). An orthographic depth buffer is drawn from many
// directions spread evenly over the sphere; a vertex is seen from a direction when
// nothing is nearer than it at its pixel.

#include <span>
#include <vector>

#include "core/mesh.h"

namespace facerelay {

struct VisibilityOptions {
  /// View directions, spread over the whole sphere (a Fibonacci lattice). Default 162:
  /// neighbouring directions about 16° apart, so every outward-facing vertex is seen
  /// within 8° of its normal from some direction.
  int directions = 162;
  /// Pixels across the square that holds the mesh's bounding sphere. Default 512:
  /// for a head of 30 cm, 0.06 cm per pixel.
  int resolution = 512;
  /// How far behind the nearest surface at its pixel a vertex may lie and still be
  /// seen, in pixels (the depth buffer samples pixel centres; a vertex's own surface
  /// is nearer than the vertex by its slope times the distance to the centre).
  /// Default 2.
  double depth_tolerance_pixels = 2.0;
};

/// The directions of VisibilityOptions: n unit vectors of a Fibonacci lattice.
/// \pre n >= 1.
Vertices fibonacci_directions(int n);

/// For each of `query` (vertices of V): the number of directions from which it is seen
/// from outside, with `occluders` (triangles into V, any orientation; e.g. every part of
/// the head) drawn into the depth buffer. 0: inside a cavity or behind another part
/// from everywhere.
/// \throw InvalidInputError when a query vertex or a corner is out of range, or an
///        option is not positive.
std::vector<int> seen_from_outside(const Vertices& V, const Triangles& occluders,
                                   std::span<const int> query,
                                   const VisibilityOptions& options = {});

}  // namespace facerelay
