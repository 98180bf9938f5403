#pragma once
// The method assembled (SPEC.md steps 1–3, 5, 6 and the sub-meshes): from a target mesh
// and a marker layout on its topology to the sparse weight matrix W that maps the #K
// key-point motions to the motions of all #V vertices. Retargeting (eq. (6)) is not part
// of W: a frame is `v = rest + W · m1` with m1 the retargeted key-point motions.

#include <Eigen/SparseCore>
#include <cstdint>
#include <string>
#include <vector>

#include "core/lip_line.h"
#include "core/marker_layout.h"
#include "core/mesh.h"
#include "core/spherical_parameterization.h"
#include "core/surface_preparation.h"
#include "core/transition_band.h"

namespace facerelay {

/// How the vertices off the parameterized skin get their row of W (first version).
enum class PartFollow : std::uint8_t {
  nearest_skin,  ///< the row of the nearest skin vertex (Euclidean, on the rest pose)
  marker,        ///< the one-hot row of a named marker (e.g. the chin for the lower teeth)
  still,         ///< a zero row: moves with the head only (upper teeth, eyeballs)
};

/// A rule for the off-skin vertices first … last (input numbering, inclusive).
struct PartRule {
  int first = 0;
  int last = -1;
  PartFollow follow = PartFollow::nearest_skin;
  std::string marker;  ///< the marker's name, for PartFollow::marker
};

/// Options of build_weights.
struct RigBuildOptions {
  /// The skin surface (holes, excluded sockets). Default: every hole centre-capped,
  /// nothing excluded.
  SurfacePreparationOptions surface;
  /// Step 1's solver. Default: preconditioned, tolerance 1e-9.
  SphericalParameterizationOptions sphere;
  /// Eq. (5)'s band. Default: d_ext = two mean key edge angles (TransitionBandOptions'
  /// own default is one), arc-projection weights. On alex_rom_3 → target_a (2 smoothing
  /// sweeps, lip masks) d_ext of 0.5 / 1 / 2 / 3 key edges scores 0.478 / 0.445 / 0.422 /
  /// 0.421 relative RMS on the narrow face and 0.488 / 0.457 / 0.444 / 0.463 on the skin.
  TransitionBandOptions band{.width = 0.0, .width_in_key_edges = 2.0};
  /// Step 5: Jacobi sweeps of eq. (1)'s convex combination over the skin's one-rings,
  /// w_ij = 1 / |X_i − X_j| on the rest mesh, applied to W's rows (the motions are
  /// linear in them, so this is the same as smoothing the motion vectors). Each
  /// smoothed row is rescaled to its own total before smoothing (1 inside the key
  /// mesh, the (d_ext − d) / d_ext falloff in the band, 0 unmoved), so smoothing
  /// redistributes weight among key points but keeps the band's falloff. Marker
  /// vertices' rows stay one-hot. The cap triangles are not used: the open mouth
  /// keeps the lips apart. Default 2.
  int smoothing_iterations = 2;
  /// Step 6: a vertex on the lower lip (lip_sides) drops the upper-lip markers'
  /// weights and vice versa, the rest rescaled to the row's total; mouth corners and
  /// non-lip markers may move both. Reapplied after every smoothing sweep. A row left
  /// with no weight takes its own lip's nearest marker (counted in
  /// BuildResult::mask_fallbacks). Needs the layout's mouth corners and lip roles and
  /// an open mouth on the skin. Default true.
  bool apply_lip_masks = true;
  /// A refinement after step 5, not in the paper: eq. (4) is piecewise linear inside a
  /// key triangle, with kinks along the key edges. When set, the rows of the vertices
  /// inside the key mesh become the bi-Laplacian interpolation, on the skin triangles of
  /// the rest mesh, of every other skin vertex's row as built: for each key point k the
  /// column x_k minimising x_kᵀ L M⁻¹ L x_k (L the cotangent Laplacian, M the lumped
  /// mass), with held rows: the key points (one-hot), the band and unmoved vertices, and
  /// the open mouth's rim (boundary vertices the lip masks reach, whose free boundary
  /// would let the inner lips swing apart); with lip masks, an upper-lip key's column is
  /// also held at zero on the lower lip and vice versa. Each refined row is clipped at
  /// zero and rescaled to sum to one, so the rows inside stay non-negative, sum to one
  /// and keep the masks; the eyes are free boundaries. On alex_rom_3 → target_a (band of
  /// two key edges, 2 sweeps, masks), off / on: narrow rel RMS 0.422 / 0.409, skin 0.444 /
  /// 0.432, p95 3.53 / 3.41 mm, lip gap p50 0.73 / 0.86 mm, p95 2.55 / 2.43 mm. Without
  /// the held rim 0.381 narrow but lip gap p95 4.10 mm; without clipping 0.395. Default true.
  bool biharmonic_inside = true;
  /// Off-skin vertices: the first rule whose range holds the vertex decides; vertices no
  /// rule names follow the nearest skin vertex. Default: none.
  std::vector<PartRule> parts;
};

/// The options for the ICT-FaceKit head (first version): mouth and eye sockets
/// (11248–14061) left out of the surface (the mouth socket cannot be parameterized
/// fold-free) and following the nearest skin vertex, like lacrimal fluid, eye blend,
/// occlusion and lashes (24591–26718); gums and tongue (14062–17038) and the lower teeth
/// (19247–21450) follow the chin marker `chin_marker`; the upper teeth (17039–19246) and
/// eyeballs (21451–24590) have zero rows (they move with the head).
RigBuildOptions ict_rig_build_options(const std::string& chin_marker = "CHIN_C");

/// How a vertex's row of W was made.
enum class RowSource : std::uint8_t {
  skin,          ///< on the parameterized skin: eq. (4)/(5), masks, smoothing
  marker,        ///< a marker vertex: one-hot
  nearest_skin,  ///< off-skin: copied from `source_vertex`
  part_marker,   ///< off-skin: a marker's one-hot row
  still,         ///< off-skin: zero row
};

/// Wall-clock seconds per step of build_weights.
struct RigBuildTimings {
  double prepare = 0.0;       ///< prepare_surface
  double parameterize = 0.0;  ///< spherical_parameterization
  double locate = 0.0;        ///< key mesh, eq. (4)/(5) for every skin vertex
  double lips = 0.0;          ///< lip line, lip sides, masks
  double smooth = 0.0;        ///< smoothing sweeps
  double refine = 0.0;        ///< biharmonic_inside
  double parts = 0.0;         ///< off-skin rows and assembling W
  double total = 0.0;
};

/// The result of build_weights.
struct BuildResult {
  /// #V_input by #K, columns in the layout's marker order.
  Eigen::SparseMatrix<double, Eigen::RowMajor> W;
  std::vector<VertexClass> vertex_class;  ///< #V_input: eq. (5) class; unmoved off the skin
  std::vector<RowSource> row_source;      ///< #V_input
  std::vector<int> source_vertex;         ///< #V_input: nearest_skin's vertex, else −1
  std::vector<LipSide> lip_side;          ///< #V_input: Upper where not classified
  std::vector<std::uint8_t> lip_reached;  ///< #V_input: 1 where lip_sides classified it
  /// #V_input by 3: each skin vertex's point on the unit sphere (step 1); NaN rows off
  /// the skin (excluded vertices, other parts). For inspection.
  Vertices sphere;
  int folded = 0;             ///< folded triangles of the parameterization
  int sphere_iterations = 0;  ///< spherical_parameterization's sweeps
  int mask_fallbacks = 0;     ///< rows the lip masks emptied (see options)
  RigBuildTimings timings;
};

/// Builds the rig's weight matrix:
/// 1. prepare_surface(target, marker vertices, options.surface);
/// 2. spherical_parameterization of it (eq. (1)–(2)), fold-free;
/// 3. the key points are the marker vertices on the sphere, the key mesh the layout's
///    key_triangles (KeyMeshLocator);
/// 4. transition_band: eq. (4) inside the key mesh, eq. (5) in the band, else unmoved;
/// 5. lip masks (options.apply_lip_masks): open_mouth_lip_line on the skin triangles,
///    lip_sides from the upper-lip markers, masks as the option says;
/// 6. smoothing (options.smoothing_iterations), then options.biharmonic_inside;
/// 7. marker vertices get one-hot rows; off-skin vertices follow options.parts.
/// \param target the rig's mesh, #V_input vertices
/// \param layout markers on target's topology, with key_triangles
/// \throw InvalidInputError naming the function: a layout that does not fit the mesh or
///        has no key triangles, a negative smoothing_iterations, a part rule naming an
///        unknown marker; and whatever prepare_surface, KeyMeshLocator, transition_band
///        and open_mouth_lip_line throw.
/// \throw SolverError when the parameterization fails (spherical_parameterization) or
///        biharmonic_inside's factorisation or solve fails.
BuildResult build_weights(const PolygonMesh& target, const MarkerLayout& layout,
                          const RigBuildOptions& options = {});

}  // namespace facerelay
