#pragma once
// The baselines a user would otherwise pick instead of the method (SPEC.md, "How
// accuracy is measured"): nearest marker, a polyharmonic RBF on the Euclidean marker
// positions, and bi-Laplacian interpolation on the mesh. Each is returned as a linear
// map W from the #K marker motions to the #V target-vertex motions, so that a frame is
// applied exactly as the method's compiled rig applies it: with the marker motions
// m (#K by 3, markers minus the actor's rest markers),
//
//     target vertex motions = W · m      (#V by 3).

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <span>

#include "core/mesh.h"

namespace facerelay {

/// Nearest marker: every vertex moves with the marker nearest to it on the target's
/// rest pose (Euclidean distance from V's row to the marker vertex's row; a tie goes to
/// the lower marker index). A marker vertex moves with its own marker.
/// \param V #V by 3 target rest positions
/// \param marker_vertices #K distinct vertex indices into V, one per marker, in marker order
/// \return #V by #K, one entry 1 per row (one-hot rows)
/// \throw InvalidInputError when there is no marker, a marker vertex is out of range or
///        two markers share a vertex.
Eigen::SparseMatrix<double> nearest_marker_weights(const Vertices& V,
                                                   std::span<const int> marker_vertices);

/// Polyharmonic radial basis function interpolation, φ(r) = r, with a linear polynomial
/// term, on the target's Euclidean marker positions m_j = V[marker_vertices[j]]. For
/// marker values f (#K) the interpolant is
///
///     s(x) = Σ_j λ_j φ(|x − m_j|) + c_0 + c_xyz · x,
///
///     [Φ  P] [λ]   [f]
///     [Pᵀ 0] [c] = [0],   Φ_ij = φ(|m_i − m_j|),   P = [1 m_j] (#K by 4),
///
/// solved once for all unit marker values (dense LU with full pivoting). Row v of W is
/// [φ(|v − m_1|) … φ(|v − m_K|), 1, v] · A⁻¹ restricted to the first #K columns, so s
/// reproduces marker values at the markers and any linear (affine) field exactly
/// everywhere.
/// \param V #V by 3 target rest positions
/// \param marker_vertices #K distinct vertex indices into V
/// \return #V by #K dense
/// \throw InvalidInputError when fewer than four markers are given, a marker vertex is
///        out of range or two markers share a vertex.
/// \throw SolverError when the system is singular (the markers lie in one plane).
Eigen::MatrixXd rbf_weights(const Vertices& V, std::span<const int> marker_vertices);

/// Bi-Laplacian interpolation on a triangle mesh: for every marker k, the motion field x
/// (#V) minimising the discrete biharmonic energy
///
///     xᵀ L M⁻¹ L x,
///
/// with L the cotangent Laplacian (L_ij = ½ (cot α_ij + cot β_ij), L_ii = −Σ_j L_ij) and
/// M the lumped (barycentric, a third of each incident triangle's area) mass matrix,
/// subject to x = 1 at marker k, 0 at the other markers and 0 at the fixed vertices
/// (the face's outer boundary, held still). The free vertices solve
/// (L M⁻¹ L)_ff x_f = −(L M⁻¹ L)_fc x_c, factored once (sparse LDLᵀ) for all #K
/// right-hand sides. Holes whose boundary is not listed in fixed_vertices (eyes, mouth)
/// are left free (natural boundary conditions).
/// \param F #F by 3 triangles of the surface (indices into V)
/// \param V #V by 3 target rest positions
/// \param marker_vertices #K distinct vertex indices, each used by F
/// \param fixed_vertices vertex indices held at zero motion (may repeat; must not be markers)
/// \return #V by #K dense; rows of vertices that no triangle of F uses are zero
/// \throw InvalidInputError when a corner, marker or fixed vertex is out of range, a
///        marker is not used by F, two markers share a vertex, a marker is fixed, a
///        triangle is degenerate (zero area), or a connected part of F has neither a
///        marker nor a fixed vertex (its energy would not determine it).
/// \throw SolverError when the factorisation or the solve fails.
Eigen::MatrixXd biharmonic_weights(const Triangles& F, const Vertices& V,
                                   std::span<const int> marker_vertices,
                                   std::span<const int> fixed_vertices);

}  // namespace facerelay
