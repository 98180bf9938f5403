#pragma once
// What a head mesh is made of, found from the mesh itself and its marker layout
// (issue 12, "any head builds fold-free"): the skin the markers sit on, the sockets that
// close its mouth and eyes from inside (which the spherical parameterization cannot map
// fold-free and which must be left out of the surface), and what each other part is:
// an eyeball, a part of the mouth above or below the bite, or something attached to the
// skin (lashes, lacrimal fluid).
//
// The analysis, in the mesh's own units and axes:
// 1. Parts: the mesh's connected parts; the skin is the part that carries the markers.
// 2. Outer skin: seen_from_outside() with the skin and the eyeballs (step 4) drawn, so
//    that what hides behind an eyeball or behind the lips is not seen (thin parts over
//    the skin, lashes, would hide the eyelids' rims, where markers sit); a skin vertex seen from at
//    least `well_seen_directions` of the directions is on the outer skin.
// 3. Pockets: each skin vertex's depth is its distance along the skin's edges from the
//    outer skin; the vertices deeper than `pocket_depth` × the skin's bounding-box
//    diagonal, in connected groups of at least `min_pocket_vertices`, are pockets (the
//    mouth and eye sockets, and the nostrils, ear canals and inner lips).
// 4. Eyeballs: parts whose vertices lie on a sphere (RMS distance to the fitted sphere
//    under `sphere_tolerance` of its radius) and cover it (the bounding box at least
//    its radius along every axis). A pocket that holds an eyeball's centre within its
//    bounding box is an eye socket.
// 5. The mouth socket: the pocket nearest the mouth corners' midpoint, within half the
//    mouth's width of it. The parts whose centre lies in its bounding box are the inner
//    mouth. Their heights along the head's up axis (from the lower-lip markers to the
//    upper-lip markers) fall in two groups (two-means): the upper teeth, which move with
//    the head, and the lower, which turn with the jaw; a part whose vertices reach both
//    groups' centres (the gums and tongue) is split between them along its edges.
// 6. Eye and mouth sockets are left out of the surface beyond the middle of their
//    harmonic depth: u = 0 on the outer skin, 1 on the socket's deepest half, and on the
//    not well seen skin between them each vertex the mean of its neighbours. Its level
//    sets are clean loops around the socket (a discrete maximum principle), where the
//    depth's own wander along the lips. Then, until none is left, skin
//    vertices where two sheets of the remaining surface meet, vertices left without a
//    face, and pieces cut off from the markers' piece are left out too, so that the
//    surface is manifold and its rims are clean holes for prepare_surface() to cap.
// Nostrils, ear canals and other pockets stay on the surface.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/marker_layout.h"
#include "core/mesh.h"
#include "core/visibility.h"

namespace facerelay {

struct HeadAnalysisOptions {
  VisibilityOptions visibility;
  /// Seen from at least this many of visibility.directions: outer skin. Default 16 of
  /// 162 (a tenth: the lips' inner faces and the sockets behind a parted mouth are seen
  /// only through the gap, from fewer).
  int well_seen_directions = 16;
  /// How deep below the outer skin a pocket starts, as a fraction of the skin's
  /// bounding-box diagonal. Default 0.006 (0.29 cm on the ICT head, 47.6 cm across).
  double pocket_depth = 0.006;
  /// Where the part of a mouth or eye socket left out of the surface starts: the level of
  /// its harmonic depth (0 on the outer skin, 1 on the socket's core, see step 6) above
  /// which vertices are left out; the inner lips and the eyelids' rims below it stay on
  /// the skin and are interpolated like the rest. Default 0.5.
  double socket_cut_level = 0.5;
  /// Smaller groups of deep vertices are not pockets. Default 20.
  int min_pocket_vertices = 20;
  /// An eyeball's vertices are within this RMS fraction of its radius from the sphere.
  /// Default 0.08.
  double sphere_tolerance = 0.08;
};

enum class PocketKind {
  mouth,  ///< the mouth socket: left out of the surface
  eye,    ///< an eye socket (holds an eyeball): left out
  other,  ///< nostril, ear canal, …: stays on the surface
};

struct Pocket {
  PocketKind kind = PocketKind::other;
  std::vector<int> vertices;                         ///< input vertices, ascending
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  ///< mean of its vertices, mesh units
};

enum class PartKind {
  skin,         ///< the markers' part
  eyeball,      ///< a sphere: moves with the head
  upper_mouth,  ///< inner mouth above the bite (upper teeth): moves with the head
  lower_mouth,  ///< inner mouth below the bite (lower teeth): turns with the jaw
  mouth_both,   ///< reaches both (gums and tongue): split along its edges
  attached,     ///< anything else (lashes, lacrimal fluid): follows the nearest skin
};

struct HeadPart {
  PartKind kind = PartKind::attached;
  std::vector<int> vertices;                         ///< input vertices, ascending
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  ///< mean of its vertices
};

struct HeadAnalysis {
  std::vector<HeadPart> parts;  ///< every connected part, parts[0] the skin
  std::vector<Pocket> pockets;  ///< the skin's pockets
  /// Input vertices left out of the surface: the mouth and eye sockets and the repairs
  /// of step 6, ascending.
  std::vector<int> excluded;
  int repaired = 0;  ///< vertices of `excluded` that step 6 added
  /// The head's frame from the layout: `up` from the lower-lip markers' mean to the
  /// upper-lip markers', made normal to the mouth corners' line; `forward` = up × r,
  /// r from the left mouth corner to the right (the subject's right): out of the face.
  /// Unit vectors; zero when the layout has no lip roles (then no mouth analysis).
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  Eigen::Vector3d forward = Eigen::Vector3d::Zero();
  /// Per skin vertex seen count (input numbering; −1 off the skin), for inspection.
  std::vector<int> seen;

  /// The part of each kind, counted.
  int count(PartKind kind) const;
  /// The first pocket of a kind, or null.
  const Pocket* pocket(PocketKind kind) const;
};

/// Analyses `mesh` (see the file comment).
/// \throw InvalidInputError naming analyse_head: a layout that does not fit the mesh,
///        markers on different parts, a mesh without faces on the markers' part, a
///        marker inside a socket that is left out (its name, vertex and socket), or a
///        bad option.
HeadAnalysis analyse_head(const PolygonMesh& mesh, const MarkerLayout& layout,
                          const HeadAnalysisOptions& options = {});

/// Lines that say what analyse_head found, for the tool's report: each kind of part
/// with its count and vertices, each pocket with its size, the excluded vertices.
std::vector<std::string> describe(const HeadAnalysis& analysis);

}  // namespace facerelay
