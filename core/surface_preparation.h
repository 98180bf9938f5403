#pragma once
// The surface the spherical parameterization runs on (SPEC.md, "What real users bring"):
// the rig's skin part, triangulated, its holes capped so that it is a closed genus-0
// triangle mesh, with maps back to the rig's own vertex order.

#include <span>
#include <vector>

#include "core/mesh.h"

namespace facerelay {

/// How one boundary loop (hole) is treated.
enum class HoleCap {
  centre_fan,  ///< a new vertex at the loop's centroid, fanned to every loop edge
  loop_fan,    ///< a fan from the loop's first vertex (no new vertex; thin triangles)
  open,        ///< left open: the caller closes it (e.g. the mouth step's own cut)
};

/// A non-default treatment for the boundary loop that passes through `vertex`.
struct HoleRequest {
  int vertex = -1;              ///< any vertex of the loop, in the input mesh's numbering
  HoleCap cap = HoleCap::open;  ///< what to do with that loop
};

struct SurfacePreparationOptions {
  /// What every hole not named in `requests` gets. Default: a centre vertex, which keeps
  /// the cap triangles about as well-shaped as the loop's edges.
  HoleCap default_cap = HoleCap::centre_fan;
  /// Per-loop exceptions, e.g. `{mouth_corner_vertex, HoleCap::open}` to leave an open
  /// mouth for the lip-line step. A request naming a vertex that is on no loop throws.
  std::vector<HoleRequest> requests;
  /// Input vertices left out of the surface, e.g. the mouth and eye sockets that close
  /// the ICT head's mouth and eyes from inside (11248–14061). Faces using any of them
  /// are dropped before the skin part is chosen, so the rims they leave become holes
  /// and are capped like the others; the excluded vertices get surface_vertex −1 (they
  /// follow the skin in a later step, as the separate parts do). Default: none.
  std::vector<int> excluded_vertices;
};

/// The skin made ready for the parameterization. Vertices `0 … skin_vertex_count − 1`
/// are input vertices (in increasing input order), the rest are cap centres; triangles
/// `0 … skin_triangle_count − 1` come from input faces, the rest are caps.
struct PreparedSurface {
  Vertices V;                     ///< #S by 3: skin vertices, then cap centres
  Triangles F;                    ///< #T by 3, the input's winding (outward if it was)
  std::vector<int> input_vertex;  ///< #S: input vertex of each vertex, −1 for a cap centre
  std::vector<int> surface_vertex;  ///< #V_input: vertex of V, −1 when not on the skin
  std::vector<int> source_face;   ///< #T: input face of each triangle, −1 for a cap
  int skin_vertex_count = 0;      ///< vertices that are input vertices
  int skin_triangle_count = 0;    ///< triangles that come from input faces
  /// The holes in V's numbering, each in the direction its faces traverse it; `caps[k]`
  /// says how hole k was treated and `cap_centre[k]` is its centre vertex or −1.
  std::vector<std::vector<int>> holes;
  std::vector<HoleCap> caps;
  std::vector<int> cap_centre;

  bool is_cap_vertex(int v) const { return v >= skin_vertex_count; }
  bool is_cap_triangle(int t) const { return t >= skin_triangle_count; }
  /// True when no hole was left open (then the surface is a closed topological sphere).
  bool is_closed() const;
};

/// Extracts the skin of `mesh`: the connected part that carries the marker vertices
/// (all of them must lie on one part; with no markers, the part with the most faces),
/// triangulates it (triangulate, quads along the shorter diagonal), and caps its boundary
/// loops as `options` says. A centre cap adds one vertex at the centroid of the loop's
/// vertices and one triangle per loop edge; a loop fan adds loop size − 2 triangles and
/// no vertex. Cap triangles continue the skin's orientation.
///
/// `options.excluded_vertices` are removed first (see there).
///
/// Checked: the result is manifold and has Euler characteristic 2 − (open holes), i.e.
/// it is a sphere with the open holes punched. For the ICT head the skin is vertices
/// 0–14061 with one hole, the neck.
/// \pre Each marker vertex is below mesh.vertex_count().
/// \throw InvalidInputError naming the function and the value: a marker vertex out of
///        range or used by no face, markers on different parts, a request naming a
///        vertex on no hole, an excluded vertex out of range, a marker on an excluded
///        vertex, a non-manifold skin (the first bad edge or vertex, in the
///        input's numbering), or a skin that is not genus 0 (its Euler characteristic and
///        genus after capping).
PreparedSurface prepare_surface(const PolygonMesh& mesh, std::span<const int> marker_vertices,
                                const SurfacePreparationOptions& options = {});

}  // namespace facerelay
