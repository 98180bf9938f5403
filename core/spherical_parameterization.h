#pragma once
// Step 1 of the method (SPEC.md): the convex-combination spherical parameterization of
// a closed genus-0 triangle mesh, Yao et al. (2009) eq. (1)–(2).

#include <Eigen/Core>

#include "core/mesh.h"

namespace facerelay {

/// How the fixed point of eq. (1)–(2) is reached. Both stop at the same state.
enum class SphericalSolver {
  /// Each iteration solves (L + σD) δ = D r for the whole mesh at once (one sparse
  /// Cholesky factorization, reused), where r is the residual of one eq. (1)–(2) step:
  /// about 25 iterations whatever the mesh size. The default.
  preconditioned,
  /// The paper's sweep, vertex by vertex, optionally over-relaxed: the number of sweeps
  /// grows with the mesh (thousands on the ICT skin), kept for comparison and tests.
  gauss_seidel,
};

struct SphericalParameterizationOptions {
  /// Converged when no vertex would move farther than this (on the unit sphere) in one
  /// more step of eq. (1)–(2), and no triangle is folded.
  double tolerance = 1e-9;
  /// Iterations (preconditioned) or sweeps (Gauss–Seidel) before giving up.
  int max_sweeps = 0;  ///< 0: 200 for preconditioned, 200,000 for Gauss–Seidel
  SphericalSolver solver = SphericalSolver::preconditioned;
  /// Over-relaxation ω of the Gauss–Seidel sweep, in (0, 2); 1 is the plain sweep.
  double relaxation = 1.0;
};

/// The result of spherical_parameterization.
struct SphericalParameterization {
  Vertices sphere;        ///< #V by 3 unit vectors, one per vertex
  int sweeps = 0;         ///< iterations (or sweeps) used
  double residual = 0.0;  ///< max distance a vertex would move in one more step of eq. (1)–(2)
  int folded = 0;         ///< folded triangles (always 0 on return; see \throw)
};

/// Maps a closed genus-0 triangle mesh onto the unit sphere, fold-free.
///
/// Start: every vertex projected from the centre of the mesh's bounding box onto the
/// unit sphere. Then the fixed point of eq. (1)–(2),
///   Q_i = Σ_j w_ij P_j / Σ_j w_ij over the one-ring of i,   (1)
///   P_i = (Q_i − c) / |Q_i − c|,                               (2)
/// with w_ij = 1 / |X_i − X_j| measured on the mesh (X = V), not on the sphere. The
/// paper writes the weight with the iterated positions P; held on the sphere, the
/// weights are those of an iteratively reweighted fit of Σ |P_i − P_j| (an L1 energy)
/// and grow without bound on the edges that shrink, which speeds the clustering that
/// collapses the plain iteration; on the mesh they are fixed, positive and symmetric
/// (a Floater-style convex combination whose smoothing step 5 reuses), and one
/// factorization serves every iteration.
///
/// The centring c: without it eq. (1)–(2) drifts towards a single point (on the capped
/// ICT skin it is fold-free near 400 sweeps, has 5,468 folds at 5k and is collapsed by
/// 20k). Here the positions are kept centred, Σ_i d_i P_i = 0 with d_i = Σ_j w_ij (one
/// Möbius-like re-centring P ← (P − s)/|P − s| after every iteration), and c is the one
/// vector that best balances the tangential pull of all vertices (least squares): the
/// stationary point of Σ w_ij |P_i − P_j|² on the sphere with the centroid pinned. The
/// result is unique up to a rotation; a mesh that is already a symmetric sphere
/// (the icosahedron, its first subdivision) maps onto itself.
///
/// Stops when the residual is below `options.tolerance` and no triangle is folded
/// (folded_triangle_count), not after a fixed number of sweeps.
///
/// Known limit: the fixed point itself can fold where a part of the surface is a bag
/// behind a narrow opening. On the ICT skin part (0–14061, neck capped) the mouth socket
/// behind the closed lips folds (580 triangles, all in 11248–13293; the Gauss–Seidel
/// sweep reaches the same state), so that case throws; with the sockets left out
/// (SurfacePreparationOptions::excluded_vertices = 11248–14061, four capped holes) the
/// face and head map fold-free in 23 iterations.
/// \param V #V by 3 vertex positions
/// \param F #F by 3 triangles, counter-clockwise seen from outside
/// \pre F is closed, manifold, genus 0 and uses every vertex (prepare_surface makes one).
/// \throw InvalidInputError naming the value: F empty or out of range, a vertex used by
///        no triangle, an edge of zero length, a vertex at the centre.
/// \throw SolverError with the residual and fold count when the iteration converges to a
///        folded map or does not converge within max_sweeps.
SphericalParameterization spherical_parameterization(
    const Vertices& V, const Triangles& F, const SphericalParameterizationOptions& options = {});

/// Triangles whose corners on the sphere are not counter-clockwise seen from outside:
/// det[a, b, c] = a · (b × c) ≤ 0.
/// \param sphere #V by 3 points on the unit sphere
/// \param F #F by 3 triangles, counter-clockwise seen from outside on the mesh
int folded_triangle_count(const Vertices& sphere, const Triangles& F);

}  // namespace facerelay
