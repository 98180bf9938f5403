#pragma once
// The method assembled (SPEC.md steps 1–3, 5, 6 and the sub-meshes): from a target mesh
// and a marker layout on its topology to the sparse weight matrix W that maps the #K
// key-point motions to the motions of all #V vertices. Retargeting (eq. (6)) is not part
// of W: a frame is `v = rest + W · m1` with m1 the retargeted key-point motions.

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <algorithm>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/key_mesh.h"
#include "core/lip_line.h"
#include "core/marker_layout.h"
#include "core/mesh.h"
#include "core/spherical_parameterization.h"
#include "core/surface_preparation.h"
#include "core/transition_band.h"
#include "core/units.h"

namespace facerelay {

/// How the vertices off the parameterized skin get their row of W (first version).
enum class PartFollow : std::uint8_t {
  nearest_skin,  ///< the row of the nearest skin vertex (Euclidean, on the rest pose)
  marker,        ///< the one-hot row of a named marker (e.g. the chin for the lower teeth)
  still,         ///< a zero row: moves with the head only (upper teeth, eyeballs)
  jaw,           ///< the jaw's row (RigBuildOptions::jaw): a rotation about the hinge
  jaw_or_still,  ///< the jaw's row or a zero row, by JawOptions' reference parts
  /// the row of the skin vertex nearest along the mesh's edges (a socket left out of the
  /// surface follows the lip or eyelid it hangs from, never the other lip it touches);
  /// a vertex no edge path joins to the skin takes the Euclidean nearest, as nearest_skin
  connected_skin,
};

/// A rule for off-skin vertices: `vertices` when not empty, else first … last (input
/// numbering, inclusive).
struct PartRule {
  int first = 0;
  int last = -1;
  PartFollow follow = PartFollow::nearest_skin;
  std::string marker;         ///< the marker's name, for PartFollow::marker
  std::vector<int> vertices;  ///< the rule's vertices (head_rig_options.h); empty: the range

  bool holds(int v) const {
    return vertices.empty() ? v >= first && v <= last
                            : std::binary_search(vertices.begin(), vertices.end(), v);
  }
};

/// How the vertices of PartFollow::jaw and jaw_or_still move: as points of a rigid jaw
/// turning about a hinge axis, read from the jaw markers' motions.
///
/// The hinge axis runs through c along a: a is the direction from `hinge_markers[0]` to
/// `hinge_markers[1]` and c their midpoint plus `hinge_offset`, on the rest mesh. With B
/// (2 by 3) an orthonormal basis of the plane normal to a, a vertex p gets the weights
/// w (one per jaw marker q_k) of minimum norm among those that minimise
///
///     |B (Σ_k w_k (q_k − c) − (p − c))|,
///
/// and 1 − Σ_k w_k goes to the hinge, which moves with the head (that share is not a
/// column of W). When the markers turn by a small rotation ω about the axis, their
/// motions are ω × (q_k − c) and the vertex moves by Σ_k w_k ω × (q_k − c) = ω × (p − c):
/// to first order, the motion of a rigid jaw, so a vertex near the hinge moves less than
/// the chin and in its own direction (with two or more markers not on one line with the
/// axis exactly; with one marker, the best multiple of its motion).
///
/// On the ICT kit's jawOpen the lower teeth turn 25.3° about the x axis through
/// (0, −0.55, 1.82) cm on the generic neutral (a rigid fit, 0.3% residual), 3.4 cm behind
/// and 1.8 cm above the JAW_*_BACK markers' midpoint; the skin markers lag the bone
/// (CHIN_C moves 0.83 of the bone's motion at its place, JAW_R/L 0.50, JAW_*_BACK 0.17),
/// so the markers far from the chin make poor carriers of the jaw.
struct JawOptions {
  /// The markers whose motions carry the jaw's. Default {"CHIN_C"}.
  std::vector<std::string> markers{"CHIN_C"};
  /// Two markers on either side of the head whose line is parallel to the hinge axis.
  /// Default {"JAW_R_BACK", "JAW_L_BACK"}. Empty: the layout has no such markers (the
  /// optical animface41), and every jaw vertex moves with the mean of `markers`' motions
  /// (a translation with them).
  std::vector<std::string> hinge_markers{"JAW_R_BACK", "JAW_L_BACK"};
  /// From the hinge markers' midpoint to a point of the axis, in the mesh's units and
  /// axes. Default zero.
  Eigen::Vector3d hinge_offset = Eigen::Vector3d::Zero();
  /// PartFollow::jaw_or_still: the input vertices that move with the jaw (e.g. the lower
  /// teeth) and with the head (the upper teeth), each ascending. A vertex of such a part
  /// takes the label of the reference vertex nearest along the part's edges, starting
  /// from the part's vertices within `seed_distance` (mesh units) of a reference vertex
  /// (Euclidean), or from every vertex when none is that near. The jaw's label gives the
  /// jaw's row, the head's a zero row. Default none.
  std::vector<int> jaw_reference;
  std::vector<int> head_reference;
  double seed_distance = 0.2;
};

/// Options of build_weights.
struct RigBuildOptions {
  /// The skin surface (holes, excluded sockets). Default: every hole centre-capped,
  /// nothing excluded.
  SurfacePreparationOptions surface;
  /// Step 1's solver. Default: preconditioned, tolerance 1e-9.
  SphericalParameterizationOptions sphere;
  /// The automatic key mesh's options, used when the layout has no key_triangles.
  KeyMeshOptions key_mesh;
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
  /// The jaw of PartFollow::jaw and jaw_or_still. Default: JawOptions' defaults.
  JawOptions jaw;
};

/// The options for the ICT-FaceKit head: mouth and eye sockets (11248–14061) left out of
/// the surface (the mouth socket cannot be parameterized fold-free) and following the
/// nearest skin vertex, like lacrimal fluid, eye blend, occlusion and lashes
/// (24591–26718); the lower teeth (19247–21450) turn with the jaw (PartFollow::jaw) read
/// from `chin_marker` and LL_C about the hinge the kit's jawOpen turns about (JawOptions),
/// and so do the lower gums and tongue, the vertices of the gums-and-tongue part
/// (14062–17038) nearer the lower teeth than the upper along the part's edges
/// (PartFollow::jaw_or_still); the upper gums, the upper teeth (17039–19246) and the
/// eyeballs (21451–24590) have zero rows (they move with the head).
///
/// Against the kit's truth, target_a as its own actor, lower teeth relative RMS (first
/// version: every jaw vertex one-hot on CHIN_C): jawOpen 0.389 → 0.187; the whole
/// alex_rom_3 take (every 5th frame) 0.510 → 0.386, the gums-and-tongue part 1.33 → 0.41
/// (the upper gums no longer follow the chin). CHIN_C alone about the hinge: 0.290 and
/// 0.356 but the incisors rise 1.5 cm too high at jawOpen (a multiple of one marker's
/// motion cannot turn its direction); CHIN_C and MENTOLAB: 0.191 and 0.414; affine
/// coordinates over CHIN_C, MENTOLAB, JAW_R/L, JAW_R/L_BACK with no hinge (the rigid
/// motion of the markers exactly): 0.443 and 0.62, because the skin markers lag the bone.
/// The cost of LL_C, a lip marker: in lip-only shapes the lower teeth follow the lower
/// lip; the kit's mouthClose alone (lips shut over a still jaw) moves them up to 34 mm
/// where the truth holds them (one-hot 4.7 mm, CHIN_C alone 3.6 mm), and the take's
/// largest lower-teeth error is 23.2 mm (one-hot 22.9, CHIN_C alone 14.2).
///
/// The kit is in centimetres; for the head in other `units` (the same mesh scaled), the
/// options' lengths (the hinge offset, the jaw's seed distance) are converted to them.
RigBuildOptions ict_rig_build_options(const std::string& chin_marker = "CHIN_C",
                                      Units units = Units::Centimetres);

/// How a vertex's row of W was made.
enum class RowSource : std::uint8_t {
  skin,          ///< on the parameterized skin: eq. (4)/(5), masks, smoothing
  marker,        ///< a marker vertex: one-hot
  nearest_skin,  ///< off-skin: copied from `source_vertex`
  part_marker,   ///< off-skin: a marker's one-hot row
  still,         ///< off-skin: zero row
  jaw,           ///< off-skin: the jaw's row (JawOptions)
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
  /// #T by 3 marker indices, CCW from outside: the layout's key mesh, or
  /// automatic_key_mesh's when the layout has none.
  Triangles key_triangles;
  int folded = 0;             ///< folded triangles of the parameterization
  int sphere_iterations = 0;  ///< spherical_parameterization's sweeps
  int mask_fallbacks = 0;     ///< rows the lip masks emptied (see options)
  RigBuildTimings timings;
};

/// Builds the rig's weight matrix:
/// 1. prepare_surface(target, marker vertices, options.surface);
/// 2. spherical_parameterization of it (eq. (1)–(2)), fold-free;
/// 3. the key points are the marker vertices on the sphere, the key mesh the layout's
///    key_triangles, or when it has none automatic_key_mesh of the key points on the
///    sphere (spherical Delaunay pruned to the face); KeyMeshLocator;
/// 4. transition_band: eq. (4) inside the key mesh, eq. (5) in the band, else unmoved;
/// 5. lip masks (options.apply_lip_masks): open_mouth_lip_line on the skin triangles,
///    lip_sides from the upper-lip markers, masks as the option says;
/// 6. smoothing (options.smoothing_iterations), then options.biharmonic_inside;
/// 7. marker vertices get one-hot rows; off-skin vertices follow options.parts.
/// \param target the rig's mesh, #V_input vertices
/// \param layout markers on target's topology, with or without key_triangles
/// \throw InvalidInputError naming the function: a layout that does not fit the mesh, a
///        negative smoothing_iterations, a part rule naming an
///        unknown marker; and whatever prepare_surface, KeyMeshLocator, transition_band
///        and open_mouth_lip_line throw.
/// \throw SolverError when the parameterization fails (spherical_parameterization) or
///        biharmonic_inside's factorisation or solve fails.
BuildResult build_weights(const PolygonMesh& target, const MarkerLayout& layout,
                          const RigBuildOptions& options = {});

}  // namespace facerelay
