#include "core/baseline_weights.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SparseCholesky>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>
#include <unordered_set>
#include <vector>

#include "core/errors.h"
#include "core/mesh_topology.h"

namespace facerelay {
namespace {

using Triplet = Eigen::Triplet<double>;

/// Throws unless every marker vertex is in [0, vertex_count) and no two share a vertex.
void check_markers(std::span<const int> marker_vertices, Eigen::Index vertex_count,
                   const char* function) {
  if (marker_vertices.empty()) throw InvalidInputError(std::string(function) + ": no marker");
  std::unordered_set<int> seen;
  for (std::size_t k = 0; k < marker_vertices.size(); ++k) {
    const int v = marker_vertices[k];
    if (v < 0 || v >= vertex_count) {
      throw InvalidInputError(std::string(function) + ": marker " + std::to_string(k) +
                              " has vertex " + std::to_string(v) + ", not in [0, " +
                              std::to_string(vertex_count) + ")");
    }
    if (!seen.insert(v).second) {
      throw InvalidInputError(std::string(function) + ": marker " + std::to_string(k) +
                              " repeats vertex " + std::to_string(v));
    }
  }
}

double cotangent(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  // cot of the angle between a and b: cos / sin = a·b / |a × b|.
  return a.dot(b) / a.cross(b).norm();
}

}  // namespace

Eigen::SparseMatrix<double> nearest_marker_weights(const Vertices& V,
                                                   std::span<const int> marker_vertices) {
  check_markers(marker_vertices, V.rows(), "nearest_marker_weights");
  const auto K = static_cast<Eigen::Index>(marker_vertices.size());
  std::vector<Triplet> entries;
  entries.reserve(static_cast<std::size_t>(V.rows()));
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    Eigen::Index nearest = 0;
    double nearest_squared = std::numeric_limits<double>::infinity();
    for (Eigen::Index k = 0; k < K; ++k) {
      const double d =
          (V.row(v) - V.row(marker_vertices[static_cast<std::size_t>(k)])).squaredNorm();
      if (d < nearest_squared) {
        nearest_squared = d;
        nearest = k;
      }
    }
    entries.emplace_back(v, nearest, 1.0);
  }
  Eigen::SparseMatrix<double> W(V.rows(), K);
  W.setFromTriplets(entries.begin(), entries.end());
  return W;
}

Eigen::MatrixXd rbf_weights(const Vertices& V, std::span<const int> marker_vertices) {
  check_markers(marker_vertices, V.rows(), "rbf_weights");
  const auto K = static_cast<Eigen::Index>(marker_vertices.size());
  if (K < 4) {
    throw InvalidInputError("rbf_weights: " + std::to_string(K) +
                            " markers, the linear term needs at least 4");
  }
  Eigen::MatrixX3d markers(K, 3);
  for (Eigen::Index k = 0; k < K; ++k)
    markers.row(k) = V.row(marker_vertices[static_cast<std::size_t>(k)]);

  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(K + 4, K + 4);
  for (Eigen::Index i = 0; i < K; ++i) {
    for (Eigen::Index j = 0; j < K; ++j) A(i, j) = (markers.row(i) - markers.row(j)).norm();
    A(i, K) = 1.0;
    A(K, i) = 1.0;
    A.block<1, 3>(i, K + 1) = markers.row(i);
    A.block<3, 1>(K + 1, i) = markers.row(i).transpose();
  }
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(A);
  if (!lu.isInvertible()) {
    throw SolverError("rbf_weights: the RBF system of " + std::to_string(K) +
                      " markers is singular (rank " + std::to_string(lu.rank()) +
                      "): are the markers coplanar?");
  }
  // The columns of A⁻¹ for unit marker values: (K + 4) by K.
  Eigen::MatrixXd unit_values = Eigen::MatrixXd::Zero(K + 4, K);
  unit_values.topRows(K).setIdentity();
  const Eigen::MatrixXd coefficients = lu.solve(unit_values);

  Eigen::MatrixXd basis(V.rows(), K + 4);
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    for (Eigen::Index j = 0; j < K; ++j) basis(v, j) = (V.row(v) - markers.row(j)).norm();
    basis(v, K) = 1.0;
    basis.block<1, 3>(v, K + 1) = V.row(v);
  }
  Eigen::MatrixXd W = basis * coefficients;
  // At a marker the interpolant is exact up to rounding; make its row exactly one-hot
  // so the marker vertex follows its marker bit for bit.
  for (Eigen::Index k = 0; k < K; ++k) {
    auto row = W.row(marker_vertices[static_cast<std::size_t>(k)]);
    row.setZero();
    row(k) = 1.0;
  }
  return W;
}

Eigen::MatrixXd biharmonic_weights(const Triangles& F, const Vertices& V,
                                   std::span<const int> marker_vertices,
                                   std::span<const int> fixed_vertices) {
  constexpr const char* kFunction = "biharmonic_weights";
  check_markers(marker_vertices, V.rows(), kFunction);
  const Eigen::Index n = V.rows();
  const auto K = static_cast<Eigen::Index>(marker_vertices.size());

  // Cotangent Laplacian (negative semi-definite) and lumped mass.
  std::vector<Triplet> entries;
  entries.reserve(static_cast<std::size_t>(F.rows()) * 12);
  Eigen::VectorXd mass = Eigen::VectorXd::Zero(n);
  std::vector<char> is_used(static_cast<std::size_t>(n), 0);
  for (Eigen::Index t = 0; t < F.rows(); ++t) {
    for (int c = 0; c < 3; ++c) {
      if (F(t, c) < 0 || F(t, c) >= n) {
        throw InvalidInputError(std::string(kFunction) + ": triangle " + std::to_string(t) +
                                " has corner " + std::to_string(F(t, c)) + ", not in [0, " +
                                std::to_string(n) + ")");
      }
    }
    const Eigen::Vector3d e1 = (V.row(F(t, 1)) - V.row(F(t, 0))).transpose();
    const Eigen::Vector3d e2 = (V.row(F(t, 2)) - V.row(F(t, 0))).transpose();
    const double area = 0.5 * e1.cross(e2).norm();
    if (!(area > 0.0)) {
      throw InvalidInputError(std::string(kFunction) + ": triangle " + std::to_string(t) +
                              " is degenerate (area " + std::to_string(area) + ")");
    }
    for (int c = 0; c < 3; ++c) {
      const int i = F(t, c);
      const int j = F(t, (c + 1) % 3);
      const int o = F(t, (c + 2) % 3);  // the corner opposite the edge i–j
      const Eigen::Vector3d a = (V.row(i) - V.row(o)).transpose();
      const Eigen::Vector3d b = (V.row(j) - V.row(o)).transpose();
      const double w = 0.5 * cotangent(a, b);
      entries.emplace_back(i, j, w);
      entries.emplace_back(j, i, w);
      entries.emplace_back(i, i, -w);
      entries.emplace_back(j, j, -w);
      mass(i) += area / 3.0;
      is_used[static_cast<std::size_t>(i)] = 1;
    }
  }
  Eigen::SparseMatrix<double> L(n, n);
  L.setFromTriplets(entries.begin(), entries.end());

  // Constrained values: −1 free, −2 fixed at zero, k ≥ 0 marker k. Unused vertices are
  // left out of the system (zero rows of W).
  std::vector<Eigen::Index> role(static_cast<std::size_t>(n), -1);
  for (Eigen::Index k = 0; k < K; ++k) {
    const int v = marker_vertices[static_cast<std::size_t>(k)];
    if (!is_used[static_cast<std::size_t>(v)]) {
      throw InvalidInputError(std::string(kFunction) + ": marker " + std::to_string(k) +
                              " is on vertex " + std::to_string(v) + ", used by no triangle");
    }
    role[static_cast<std::size_t>(v)] = k;
  }
  for (const int v : fixed_vertices) {
    if (v < 0 || v >= n) {
      throw InvalidInputError(std::string(kFunction) + ": fixed vertex " + std::to_string(v) +
                              " not in [0, " + std::to_string(n) + ")");
    }
    if (role[static_cast<std::size_t>(v)] >= 0) {
      throw InvalidInputError(std::string(kFunction) + ": vertex " + std::to_string(v) +
                              " is both fixed and marker " +
                              std::to_string(role[static_cast<std::size_t>(v)]));
    }
    role[static_cast<std::size_t>(v)] = -2;
  }

  // Every connected part needs a constraint, or its energy has a constant null space.
  const ConnectedComponents parts = connected_components(F, static_cast<std::size_t>(n));
  std::vector<char> is_anchored(static_cast<std::size_t>(parts.count), 0);
  for (Eigen::Index v = 0; v < n; ++v) {
    if (role[static_cast<std::size_t>(v)] != -1)
      is_anchored[static_cast<std::size_t>(parts.component[static_cast<std::size_t>(v)])] = 1;
  }
  for (Eigen::Index v = 0; v < n; ++v) {
    const int part = parts.component[static_cast<std::size_t>(v)];
    if (is_used[static_cast<std::size_t>(v)] && !is_anchored[static_cast<std::size_t>(part)]) {
      throw InvalidInputError(std::string(kFunction) + ": the connected part of vertex " +
                              std::to_string(v) + " has no marker and no fixed vertex");
    }
  }

  std::vector<Eigen::Index> free_index(static_cast<std::size_t>(n), -1);
  std::vector<Eigen::Index> free_vertex;
  for (Eigen::Index v = 0; v < n; ++v) {
    if (is_used[static_cast<std::size_t>(v)] && role[static_cast<std::size_t>(v)] == -1) {
      free_index[static_cast<std::size_t>(v)] = static_cast<Eigen::Index>(free_vertex.size());
      free_vertex.push_back(v);
    }
  }

  // Q = L M⁻¹ L, defined on the used vertices (unused ones have zero rows in L).
  Eigen::VectorXd inverse_mass = Eigen::VectorXd::Zero(n);
  for (Eigen::Index v = 0; v < n; ++v) {
    if (mass(v) > 0.0) inverse_mass(v) = 1.0 / mass(v);
  }
  const Eigen::SparseMatrix<double> Q = L * inverse_mass.asDiagonal() * L;

  // Split Q into the free block and the free-by-marker block (fixed values are zero
  // and drop out of the right-hand side).
  const auto free_count = static_cast<Eigen::Index>(free_vertex.size());
  std::vector<Triplet> free_free;
  std::vector<Triplet> free_marker;
  for (Eigen::Index col = 0; col < Q.outerSize(); ++col) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(Q, col); it; ++it) {
      const Eigen::Index r = free_index[static_cast<std::size_t>(it.row())];
      if (r < 0) continue;
      const Eigen::Index c = free_index[static_cast<std::size_t>(col)];
      const Eigen::Index k = role[static_cast<std::size_t>(col)];
      if (c >= 0) {
        free_free.emplace_back(r, c, it.value());
      } else if (k >= 0) {
        free_marker.emplace_back(r, k, it.value());
      }
    }
  }
  Eigen::SparseMatrix<double> Q_ff(free_count, free_count);
  Q_ff.setFromTriplets(free_free.begin(), free_free.end());
  Eigen::SparseMatrix<double> Q_fk(free_count, K);
  Q_fk.setFromTriplets(free_marker.begin(), free_marker.end());

  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(n, K);
  for (Eigen::Index k = 0; k < K; ++k) W(marker_vertices[static_cast<std::size_t>(k)], k) = 1.0;
  if (free_count == 0) return W;

  const Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(Q_ff);
  if (solver.info() != Eigen::Success) {
    throw SolverError(std::string(kFunction) + ": the LDLT factorisation of the " +
                      std::to_string(free_count) + " free vertices failed");
  }
  const Eigen::MatrixXd rhs = -Eigen::MatrixXd(Q_fk);
  const Eigen::MatrixXd x = solver.solve(rhs);
  if (solver.info() != Eigen::Success || !x.allFinite()) {
    throw SolverError(std::string(kFunction) + ": the solve for " + std::to_string(K) +
                      " markers failed");
  }
  for (Eigen::Index r = 0; r < free_count; ++r)
    W.row(free_vertex[static_cast<std::size_t>(r)]) = x.row(r);
  return W;
}

}  // namespace facerelay
