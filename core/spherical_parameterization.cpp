#include "core/spherical_parameterization.h"

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/mesh_topology.h"

namespace facerelay {
namespace {

// The one-ring weights of eq. (1) in compressed rows, with d_i = Σ_j w_ij.
struct WeightedGraph {
  VertexAdjacency adjacency;
  std::vector<double> weight;  // parallel to adjacency.neighbours
  Eigen::VectorXd degree;      // #V
};

WeightedGraph weighted_graph(const Vertices& V, const Triangles& F) {
  WeightedGraph graph;
  graph.adjacency = vertex_adjacency(F, static_cast<std::size_t>(V.rows()));
  const auto& a = graph.adjacency;
  graph.weight.resize(a.neighbours.size());
  graph.degree.setZero(V.rows());
  for (Eigen::Index i = 0; i < V.rows(); ++i) {
    if (a.offsets[i] == a.offsets[i + 1])
      throw InvalidInputError("spherical_parameterization: vertex " + std::to_string(i) +
                              " is used by no triangle");
    for (int k = a.offsets[i]; k < a.offsets[i + 1]; ++k) {
      const double length = (V.row(i) - V.row(a.neighbours[k])).norm();
      if (!(length > 0.0) || !std::isfinite(length))
        throw InvalidInputError("spherical_parameterization: edge (" + std::to_string(i) + ", " +
                                std::to_string(a.neighbours[k]) + ") has length " +
                                std::to_string(length));
      graph.weight[k] = 1.0 / length;
      graph.degree[i] += graph.weight[k];
    }
  }
  return graph;
}

// Q_i of eq. (1) for every vertex.
Vertices convex_combinations(const WeightedGraph& graph, const Vertices& P) {
  Vertices Q(P.rows(), 3);
  const auto& a = graph.adjacency;
  for (Eigen::Index i = 0; i < P.rows(); ++i) {
    Eigen::RowVector3d sum = Eigen::RowVector3d::Zero();
    for (int k = a.offsets[i]; k < a.offsets[i + 1]; ++k) sum += graph.weight[k] * P.row(a.neighbours[k]);
    Q.row(i) = sum / graph.degree[i];
  }
  return Q;
}

// The c of eq. (2): minimizes Σ d_i |T_i (Q_i − c)|², T_i the tangent projector at P_i.
Eigen::Vector3d balancing_centre(const WeightedGraph& graph, const Vertices& P, const Vertices& Q) {
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (Eigen::Index i = 0; i < P.rows(); ++i) {
    const Eigen::Vector3d p = P.row(i).transpose();
    const Eigen::Matrix3d T = Eigen::Matrix3d::Identity() - p * p.transpose();
    M += graph.degree[i] * T;
    b += graph.degree[i] * (T * Q.row(i).transpose());
  }
  Eigen::FullPivLU<Eigen::Matrix3d> lu(M);
  if (!lu.isInvertible()) return Eigen::Vector3d::Zero();
  return lu.solve(b);
}

// Max over vertices of |P_i − (Q_i − c)/|Q_i − c||: how far one step of eq. (1)–(2) moves.
double step_residual(const WeightedGraph& graph, const Vertices& P, Vertices* R = nullptr) {
  const Vertices Q = convex_combinations(graph, P);
  const Eigen::RowVector3d c = balancing_centre(graph, P, Q).transpose();
  if (R != nullptr) R->resize(P.rows(), 3);
  double largest = 0.0;
  for (Eigen::Index i = 0; i < P.rows(); ++i) {
    Eigen::RowVector3d target = Q.row(i) - c;
    const double norm = target.norm();
    target = norm > 0.0 ? Eigen::RowVector3d(target / norm) : Eigen::RowVector3d(P.row(i));
    const Eigen::RowVector3d r = target - P.row(i);
    largest = std::max(largest, r.norm());
    if (R != nullptr) R->row(i) = r;
  }
  return largest;
}

void normalize_rows(Vertices& P) {
  for (Eigen::Index i = 0; i < P.rows(); ++i) {
    const double norm = P.row(i).norm();
    if (norm > 0.0) P.row(i) /= norm;
  }
}

// Moves the points along the sphere, P ← (P − s)/|P − s| (a central projection from s,
// orientation-preserving for |s| < 1), until Σ d_i P_i = 0. Newton on s: the centroid
// moves by −M s with M = Σ d_i (I − P_i P_iᵀ) / Σ d_i.
void recentre(Vertices& P, const Eigen::VectorXd& degree) {
  const double total = degree.sum();
  for (int step = 0; step < 20; ++step) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
    for (Eigen::Index i = 0; i < P.rows(); ++i) {
      const Eigen::Vector3d p = P.row(i).transpose();
      m += degree[i] * p;
      M += degree[i] * (Eigen::Matrix3d::Identity() - p * p.transpose());
    }
    m /= total;
    M /= total;
    if (m.norm() < 1e-15) return;
    Eigen::FullPivLU<Eigen::Matrix3d> lu(M);
    Eigen::Vector3d s = lu.isInvertible() ? Eigen::Vector3d(lu.solve(m)) : m;
    const double limit = 0.5;  // far from 1, so the projection stays a bijection
    if (s.norm() > limit) s *= limit / s.norm();
    P.rowwise() -= s.transpose();
    normalize_rows(P);
  }
}

Vertices initial_projection(const Vertices& V) {
  const Eigen::RowVector3d centre = (V.colwise().minCoeff() + V.colwise().maxCoeff()) / 2.0;
  Vertices P = V.rowwise() - centre;
  for (Eigen::Index i = 0; i < P.rows(); ++i) {
    const double norm = P.row(i).norm();
    if (!(norm > 0.0))
      throw InvalidInputError("spherical_parameterization: vertex " + std::to_string(i) +
                              " lies at the centre of the mesh, it has no direction");
    P.row(i) /= norm;
  }
  return P;
}

// L + σD as a sparse matrix, L_ij = −w_ij, L_ii = d_i.
Eigen::SparseMatrix<double> shifted_laplacian(const WeightedGraph& graph, double sigma) {
  const auto& a = graph.adjacency;
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(a.neighbours.size() + static_cast<std::size_t>(graph.degree.size()));
  for (Eigen::Index i = 0; i < graph.degree.size(); ++i) {
    entries.emplace_back(i, i, (1.0 + sigma) * graph.degree[i]);
    for (int k = a.offsets[i]; k < a.offsets[i + 1]; ++k)
      entries.emplace_back(i, a.neighbours[k], -graph.weight[k]);
  }
  Eigen::SparseMatrix<double> A(graph.degree.size(), graph.degree.size());
  A.setFromTriplets(entries.begin(), entries.end());
  return A;
}

[[noreturn]] void fail(const std::string& why, int sweeps, double residual, int folded) {
  std::ostringstream message;
  message << "spherical_parameterization: " << why << " after " << sweeps
          << " iterations: residual " << std::scientific << std::setprecision(2) << residual << ", "
          << folded << " folded triangles";
  throw SolverError(message.str());
}

}  // namespace

int folded_triangle_count(const Vertices& sphere, const Triangles& F) {
  int folded = 0;
  for (Eigen::Index t = 0; t < F.rows(); ++t) {
    const Eigen::Vector3d a = sphere.row(F(t, 0)), b = sphere.row(F(t, 1)), c = sphere.row(F(t, 2));
    if (!(a.dot(b.cross(c)) > 0.0)) ++folded;
  }
  return folded;
}

SphericalParameterization spherical_parameterization(const Vertices& V, const Triangles& F,
                                                     const SphericalParameterizationOptions& options) {
  if (F.rows() == 0) throw InvalidInputError("spherical_parameterization: the mesh has no triangles");
  if (!(options.relaxation > 0.0 && options.relaxation < 2.0))
    throw InvalidInputError("spherical_parameterization: relaxation " +
                            std::to_string(options.relaxation) + " outside (0, 2)");
  const WeightedGraph graph = weighted_graph(V, F);  // checks the corner range too
  const bool is_preconditioned = options.solver == SphericalSolver::preconditioned;
  const int max_sweeps = options.max_sweeps > 0 ? options.max_sweeps : (is_preconditioned ? 200 : 200000);

  SphericalParameterization result;
  result.sphere = initial_projection(V);
  Vertices& P = result.sphere;
  recentre(P, graph.degree);

  if (is_preconditioned) {
    // σ of the order of the smallest non-zero eigenvalue of D⁻¹L (about 4/#V on a
    // sphere-like mesh): small enough that smooth errors shrink by roughly 0.4 per
    // iteration, large enough to keep L + σD well conditioned.
    const double sigma = 1.0 / static_cast<double>(V.rows());
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(shifted_laplacian(graph, sigma));
    if (solver.info() != Eigen::Success) fail("factorization failed", 0, 0.0, 0);
    const double total = graph.degree.sum();
    Vertices R;
    Eigen::MatrixXd rhs(V.rows(), 3);
    for (int iteration = 1; iteration <= max_sweeps; ++iteration) {
      result.residual = step_residual(graph, P, &R);
      if (result.residual < options.tolerance) {
        result.folded = folded_triangle_count(P, F);
        if (result.folded == 0) return result;
        fail("converged to a folded map", result.sweeps, result.residual, result.folded);
      }
      // D r with its constant part removed (that part would only translate P, which the
      // re-centring undoes), so that L + σD need not absorb it with a 1/σ gain.
      rhs = graph.degree.asDiagonal() * R;
      const Eigen::RowVector3d mean = rhs.colwise().sum() / total;
      rhs -= graph.degree * mean;
      const Eigen::MatrixXd delta = solver.solve(rhs);
      P += delta;
      normalize_rows(P);
      recentre(P, graph.degree);
      result.sweeps = iteration;
    }
  } else {
    const auto& a = graph.adjacency;
    const double omega = options.relaxation;
    Eigen::Vector3d c = balancing_centre(graph, P, convex_combinations(graph, P));
    for (int sweep = 1; sweep <= max_sweeps; ++sweep) {
      for (Eigen::Index i = 0; i < P.rows(); ++i) {
        Eigen::RowVector3d q = Eigen::RowVector3d::Zero();
        for (int k = a.offsets[i]; k < a.offsets[i + 1]; ++k) q += graph.weight[k] * P.row(a.neighbours[k]);
        q = q / graph.degree[i] - c.transpose();
        const double norm = q.norm();
        if (!(norm > 0.0)) continue;
        Eigen::RowVector3d p = P.row(i) + omega * (q / norm - P.row(i));
        P.row(i) = p / p.norm();
      }
      recentre(P, graph.degree);
      result.sweeps = sweep;
      c = balancing_centre(graph, P, convex_combinations(graph, P));
      result.residual = step_residual(graph, P);
      if (result.residual < options.tolerance) {
        result.folded = folded_triangle_count(P, F);
        if (result.folded == 0) return result;
        fail("converged to a folded map", result.sweeps, result.residual, result.folded);
      }
    }
  }
  result.folded = folded_triangle_count(P, F);
  fail("no convergence", result.sweeps, result.residual, result.folded);
}

}  // namespace facerelay
