#include "core/rig_builder.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <queue>
#include <span>
#include <string>
#include <utility>

#include "core/edge_distance.h"
#include "core/errors.h"
#include "core/mesh_topology.h"
#include "core/spherical_barycentric.h"

namespace facerelay {
namespace {

using Clock = std::chrono::steady_clock;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

/// Which key points a vertex may not use: 0 none, else the lip it is on.
enum class Mask : std::uint8_t { none, upper, lower };

/// The lip masks of every skin vertex, and the columns each forbids.
struct LipMasks {
  std::vector<Mask> mask;                  ///< #S
  std::vector<std::uint8_t> is_upper_key;  ///< #K
  std::vector<std::uint8_t> is_lower_key;  ///< #K
  std::vector<int> upper_keys;             ///< marker indices
  std::vector<int> lower_keys;
};

/// Zeroes the forbidden columns of row i and rescales it to `total`; a row left empty
/// takes the own lip's nearest key point (Euclidean on X). Returns whether it fell back.
bool apply_mask(RowMatrix& R, Eigen::Index i, double total, const LipMasks& masks,
                const Vertices& X, const std::vector<int>& key_vertex) {
  const Mask m = masks.mask[static_cast<std::size_t>(i)];
  if (m == Mask::none || total <= 0.0) return false;
  const std::vector<std::uint8_t>& forbidden =
      m == Mask::lower ? masks.is_upper_key : masks.is_lower_key;
  double kept = 0.0;
  bool changed = false;
  for (Eigen::Index k = 0; k < R.cols(); ++k) {
    if (forbidden[static_cast<std::size_t>(k)] && R(i, k) != 0.0) {
      R(i, k) = 0.0;
      changed = true;
    }
    kept += R(i, k);
  }
  if (!changed) return false;
  if (kept > 1e-12) {
    R.row(i) *= total / kept;
    return false;
  }
  const std::vector<int>& own = m == Mask::lower ? masks.lower_keys : masks.upper_keys;
  int best = -1;
  double best_d = std::numeric_limits<double>::infinity();
  for (const int k : own) {
    const double d = (X.row(i) - X.row(key_vertex[static_cast<std::size_t>(k)])).squaredNorm();
    if (d < best_d) best_d = d, best = k;
  }
  R.row(i).setZero();
  if (best >= 0) R(i, best) = total;
  return true;
}

/// The refinement of RigBuildOptions::biharmonic_inside: the rows of the free vertices
/// (inside the key mesh, on a skin triangle, not key points, not on the mouth's rim)
/// become the minimiser of Σ_k x_kᵀ L M⁻¹ L x_k with every other row of R held as it is
/// (cotangent Laplacian L and lumped mass M on the skin triangles F over X); a lip-key
/// column is also held at zero on the other lip's masked vertices. The refined rows are
/// clipped at zero, rescaled to one and masked. Returns the rows the masks emptied.
int refine_inside_biharmonic(RowMatrix& R, const Vertices& X, const Triangles& F,
                             const std::vector<BandWeights>& band,
                             const std::vector<std::uint8_t>& is_key, const LipMasks& masks,
                             const std::vector<int>& key_vertex) {
  using Sparse = Eigen::SparseMatrix<double>;
  const Eigen::Index n = X.rows();
  std::vector<Eigen::Triplet<double>> entries;
  Eigen::VectorXd mass = Eigen::VectorXd::Zero(n);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const int c[3] = {F(f, 0), F(f, 1), F(f, 2)};
    const Eigen::Vector3d p[3] = {X.row(c[0]).transpose(), X.row(c[1]).transpose(),
                                  X.row(c[2]).transpose()};
    const double doubled_area = (p[1] - p[0]).cross(p[2] - p[0]).norm();
    if (!(doubled_area > 0.0)) continue;  // a degenerate triangle adds no energy
    for (int j = 0; j < 3; ++j) {
      mass(c[j]) += doubled_area / 6.0;
      const Eigen::Vector3d u = p[(j + 1) % 3] - p[j];
      const Eigen::Vector3d w = p[(j + 2) % 3] - p[j];
      const double half_cot = 0.5 * u.dot(w) / doubled_area;
      const int a = c[(j + 1) % 3], b = c[(j + 2) % 3];
      entries.emplace_back(a, b, half_cot);
      entries.emplace_back(b, a, half_cot);
      entries.emplace_back(a, a, -half_cot);
      entries.emplace_back(b, b, -half_cot);
    }
  }
  Sparse L(n, n);
  L.setFromTriplets(entries.begin(), entries.end());
  Eigen::VectorXd inverse_mass(n);
  for (Eigen::Index i = 0; i < n; ++i) inverse_mass(i) = mass(i) > 0.0 ? 1.0 / mass(i) : 0.0;
  const Sparse Q = L * inverse_mass.asDiagonal() * L;

  // Each column is solved with the vertices that may not use it (the other lip's
  // masked vertices) held at zero: three column groups, three factorisations.
  // The open mouth's rim (boundary vertices a lip mask reaches) keeps its rows: the
  // natural boundary there would let the lips' inner edges swing apart.
  std::vector<std::uint8_t> on_rim(static_cast<std::size_t>(n), 0);
  {
    std::vector<std::pair<int, int>> edges;
    for (Eigen::Index f = 0; f < F.rows(); ++f) {
      for (int j = 0; j < 3; ++j) {
        const int a = F(f, j), b = F(f, (j + 1) % 3);
        edges.emplace_back(std::min(a, b), std::max(a, b));
      }
    }
    std::sort(edges.begin(), edges.end());
    for (std::size_t e = 0; e < edges.size();) {
      std::size_t end = e;
      while (end < edges.size() && edges[end] == edges[e]) ++end;
      if (end - e == 1) {
        for (const int v : {edges[e].first, edges[e].second}) {
          const auto u = static_cast<std::size_t>(v);
          if (!masks.mask.empty() && masks.mask[u] != Mask::none) on_rim[u] = 1;
        }
      }
      e = end;
    }
  }
  const auto inside = [&](std::size_t u) {
    return mass(static_cast<Eigen::Index>(u)) > 0.0 && !is_key[u] && !on_rim[u] &&
           band[u].vertex_class == VertexClass::inside;
  };
  RowMatrix refined = R;
  for (const Mask barred : {Mask::none, Mask::upper, Mask::lower}) {
    // barred: the mask of the vertices that may not use this group's columns.
    std::vector<Eigen::Index> columns;
    for (Eigen::Index k = 0; k < R.cols(); ++k) {
      const auto uk = static_cast<std::size_t>(k);
      const bool upper = !masks.is_upper_key.empty() && masks.is_upper_key[uk];
      const bool lower = !masks.is_lower_key.empty() && masks.is_lower_key[uk];
      const Mask group = upper ? Mask::lower : lower ? Mask::upper : Mask::none;
      if (group == barred) columns.push_back(k);
    }
    if (columns.empty()) continue;
    std::vector<Eigen::Index> index(static_cast<std::size_t>(n));
    std::vector<Eigen::Index> free_vertices, fixed_vertices;
    std::vector<std::uint8_t> is_free(static_cast<std::size_t>(n), 0);
    for (Eigen::Index i = 0; i < n; ++i) {
      const auto u = static_cast<std::size_t>(i);
      is_free[u] = inside(u) && (barred == Mask::none || masks.mask[u] != barred);
      std::vector<Eigen::Index>& list = is_free[u] ? free_vertices : fixed_vertices;
      index[u] = static_cast<Eigen::Index>(list.size());
      list.push_back(i);
    }
    if (free_vertices.empty()) continue;
    std::vector<Eigen::Triplet<double>> ff, fc;
    for (Eigen::Index col = 0; col < Q.outerSize(); ++col) {
      for (Sparse::InnerIterator it(Q, col); it; ++it) {
        const auto r = static_cast<std::size_t>(it.row());
        const auto c = static_cast<std::size_t>(it.col());
        if (!is_free[r]) continue;
        (is_free[c] ? ff : fc)
            .emplace_back(static_cast<int>(index[r]), static_cast<int>(index[c]), it.value());
      }
    }
    const auto free_count = static_cast<Eigen::Index>(free_vertices.size());
    const auto fixed_count = static_cast<Eigen::Index>(fixed_vertices.size());
    const auto column_count = static_cast<Eigen::Index>(columns.size());
    Sparse Qff(free_count, free_count), Qfc(free_count, fixed_count);
    Qff.setFromTriplets(ff.begin(), ff.end());
    Qfc.setFromTriplets(fc.begin(), fc.end());
    Eigen::MatrixXd fixed(fixed_count, column_count);
    for (Eigen::Index j = 0; j < fixed_count; ++j) {
      for (Eigen::Index c = 0; c < column_count; ++c)
        fixed(j, c) =
            R(fixed_vertices[static_cast<std::size_t>(j)], columns[static_cast<std::size_t>(c)]);
    }
    const Eigen::SimplicialLDLT<Sparse> solver(Qff);
    if (solver.info() != Eigen::Success) {
      throw SolverError("build_weights: biharmonic_inside could not factor the bi-Laplacian of " +
                        std::to_string(free_count) + " vertices inside the key mesh");
    }
    const Eigen::MatrixXd solved = solver.solve(-(Qfc * fixed));
    if (solver.info() != Eigen::Success || !solved.allFinite()) {
      throw SolverError("build_weights: biharmonic_inside's solve failed");
    }
    for (Eigen::Index j = 0; j < free_count; ++j) {
      for (Eigen::Index c = 0; c < column_count; ++c)
        refined(free_vertices[static_cast<std::size_t>(j)], columns[static_cast<std::size_t>(c)]) =
            solved(j, c);
    }
  }
  int fallbacks = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!inside(static_cast<std::size_t>(i))) continue;
    const Eigen::RowVectorXd row = refined.row(i).cwiseMax(0.0);
    const double sum = row.sum();
    if (sum <= 1e-12) continue;  // nothing positive: keep the method's own row
    R.row(i) = row / sum;
    if (apply_mask(R, i, 1.0, masks, X, key_vertex)) ++fallbacks;
  }
  return fallbacks;
}

/// The jaw's rows (JawOptions): #P by #K weights, P the input vertices `vertices`.
RowMatrix jaw_rows(const Vertices& V, const MarkerLayout& layout, const JawOptions& jaw,
                   const std::vector<int>& vertices) {
  const std::string who = "build_weights: ";
  std::vector<int> keys;
  for (const std::string& name : jaw.markers) {
    const int k = layout.marker_index(name);
    if (k < 0) {
      throw InvalidInputError(who + "jaw marker '" + name + "' is not in layout '" + layout.name +
                              "'");
    }
    keys.push_back(k);
  }
  if (keys.empty()) throw InvalidInputError(who + "jaw.markers is empty");
  RowMatrix rows = RowMatrix::Zero(static_cast<Eigen::Index>(vertices.size()),
                                   static_cast<Eigen::Index>(layout.markers.size()));
  if (jaw.hinge_markers.empty()) {
    for (Eigen::Index i = 0; i < rows.rows(); ++i) {
      for (const int k : keys) rows(i, k) += 1.0 / static_cast<double>(keys.size());
    }
    return rows;
  }
  if (jaw.hinge_markers.size() != 2) {
    throw InvalidInputError(who + "jaw.hinge_markers names " +
                            std::to_string(jaw.hinge_markers.size()) + " markers, want 2 or none");
  }
  Eigen::Vector3d ends[2];
  for (int e = 0; e < 2; ++e) {
    const std::string& name = jaw.hinge_markers[static_cast<std::size_t>(e)];
    const int k = layout.marker_index(name);
    if (k < 0) {
      throw InvalidInputError(who + "jaw hinge marker '" + name + "' is not in layout '" +
                              layout.name + "'");
    }
    ends[e] = V.row(layout.markers[static_cast<std::size_t>(k)].vertex).transpose();
  }
  const Eigen::Vector3d axis = ends[1] - ends[0];
  if (!(axis.norm() > 0.0) || !jaw.hinge_offset.allFinite()) {
    throw InvalidInputError(who + "the jaw hinge markers '" + jaw.hinge_markers[0] + "' and '" +
                            jaw.hinge_markers[1] + "' give no axis (same place or bad offset)");
  }
  const Eigen::Vector3d c = 0.5 * (ends[0] + ends[1]) + jaw.hinge_offset;
  const Eigen::Vector3d u = axis.normalized().unitOrthogonal();
  const Eigen::Vector3d v = axis.normalized().cross(u);
  Eigen::Matrix<double, 2, 3> B;
  B.row(0) = u.transpose();
  B.row(1) = v.transpose();
  const auto n = static_cast<Eigen::Index>(keys.size());
  Eigen::Matrix<double, 2, Eigen::Dynamic> A(2, n);
  for (Eigen::Index j = 0; j < n; ++j) {
    const int vertex =
        layout.markers[static_cast<std::size_t>(keys[static_cast<std::size_t>(j)])].vertex;
    A.col(j) = B * (V.row(vertex).transpose() - c);
  }
  // Minimum-norm least squares: exact for markers spanning the plane, the best multiple
  // of one marker's motion otherwise.
  const Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> solver{Eigen::MatrixXd(A)};
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    const Eigen::Vector2d b = B * (V.row(vertices[i]).transpose() - c);
    const Eigen::VectorXd w = solver.solve(b);
    for (Eigen::Index j = 0; j < n; ++j)
      rows(static_cast<Eigen::Index>(i), keys[static_cast<std::size_t>(j)]) += w(j);
  }
  return rows;
}

/// JawOptions' labels for the vertices `part` (one part's input vertices): 1 where the
/// nearest reference vertex along the part's edges is a jaw reference, else 0.
std::vector<std::uint8_t> jaw_labels(const PolygonMesh& mesh, const JawOptions& jaw,
                                     const std::vector<int>& part) {
  const auto is_inside = [&](const std::vector<int>& reference) {
    return !reference.empty() && std::all_of(reference.begin(), reference.end(), [&](int v) {
      return v >= 0 && static_cast<std::size_t>(v) < mesh.vertex_count();
    });
  };
  if (!is_inside(jaw.jaw_reference) || !is_inside(jaw.head_reference)) {
    throw InvalidInputError(
        "build_weights: jaw_or_still needs jaw.jaw_reference and jaw.head_reference, "
        "vertices inside the mesh, got " +
        std::to_string(jaw.jaw_reference.size()) + " and " +
        std::to_string(jaw.head_reference.size()) + " vertices");
  }
  std::vector<int> local(mesh.vertex_count(), -1);
  for (std::size_t i = 0; i < part.size(); ++i)
    local[static_cast<std::size_t>(part[i])] = static_cast<int>(i);
  std::vector<std::vector<int>> ring(part.size());
  for (std::size_t f = 0; f + 1 < mesh.offsets.size(); ++f) {
    const int first = mesh.offsets[f], end = mesh.offsets[f + 1];
    for (int i = first; i < end; ++i) {
      const int a = local[static_cast<std::size_t>(mesh.corners[static_cast<std::size_t>(i)])];
      const int b = local[static_cast<std::size_t>(
          mesh.corners[static_cast<std::size_t>(i + 1 < end ? i + 1 : first)])];
      if (a < 0 || b < 0) continue;
      ring[static_cast<std::size_t>(a)].push_back(b);
      ring[static_cast<std::size_t>(b)].push_back(a);
    }
  }
  // Each vertex's Euclidean distance to the nearest reference vertex of either kind.
  std::vector<double> distance(part.size(), std::numeric_limits<double>::infinity());
  std::vector<std::uint8_t> label(part.size(), 0);
  for (std::size_t i = 0; i < part.size(); ++i) {
    for (const auto& [reference, is_jaw] : {std::pair{&jaw.jaw_reference, std::uint8_t{1}},
                                            std::pair{&jaw.head_reference, std::uint8_t{0}}}) {
      for (const int r : *reference) {
        if (local[static_cast<std::size_t>(r)] >= 0) continue;  // the part's own vertex
        const double d = (mesh.V.row(part[i]) - mesh.V.row(r)).norm();
        if (d < distance[i]) distance[i] = d, label[i] = is_jaw;
      }
    }
  }
  const bool any_seed = std::any_of(distance.begin(), distance.end(),
                                    [&](double d) { return d < jaw.seed_distance; });
  using Entry = std::pair<double, int>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> queue;
  for (std::size_t i = 0; i < part.size(); ++i) {
    if (any_seed && !(distance[i] < jaw.seed_distance)) {
      distance[i] = std::numeric_limits<double>::infinity();
    } else {
      queue.emplace(distance[i], static_cast<int>(i));
    }
  }
  while (!queue.empty()) {  // multi-source Dijkstra along the part's edges
    const auto [d, i] = queue.top();
    queue.pop();
    const auto ui = static_cast<std::size_t>(i);
    if (d > distance[ui]) continue;
    for (const int j : ring[ui]) {
      const auto uj = static_cast<std::size_t>(j);
      const double next = d + (mesh.V.row(part[ui]) - mesh.V.row(part[uj])).norm();
      if (next < distance[uj]) {
        distance[uj] = next;
        label[uj] = label[ui];
        queue.emplace(next, j);
      }
    }
  }
  return label;
}

}  // namespace

RigBuildOptions ict_rig_build_options(const std::string& chin_marker, Units units) {
  RigBuildOptions options;
  for (int v = 11248; v <= 14061; ++v) options.surface.excluded_vertices.push_back(v);
  options.parts = {
      {11248, 14061, PartFollow::nearest_skin, {}, {}},  // mouth and eye sockets
      {14062, 17038, PartFollow::jaw_or_still, {}, {}},  // gums and tongue
      {17039, 19246, PartFollow::still, {}, {}},         // upper teeth
      {19247, 21450, PartFollow::jaw, {}, {}},           // lower teeth
      {21451, 24590, PartFollow::still, {}, {}},         // eyeballs
      {24591, 26718, PartFollow::nearest_skin, {}, {}},  // lacrimal fluid, eye blend, lashes
  };
  // The chin and the lower lip's centre: with the hinge they span the jaw's plane of
  // rotation (see JawOptions), and they lag the bone least (0.83 and 0.89 of its motion).
  options.jaw.markers = {chin_marker, "LL_C"};
  options.jaw.hinge_markers = {"JAW_R_BACK", "JAW_L_BACK"};
  // The kit's jawOpen hinge on the generic neutral, (0, -0.55, 1.82) cm, from the
  // JAW_*_BACK midpoint (0, -2.36, 5.17) cm.
  const double cm = unit_scale(Units::Centimetres, units);
  options.jaw.hinge_offset = cm * Eigen::Vector3d(0.0, 1.81, -3.35);
  options.jaw.seed_distance = cm * JawOptions{}.seed_distance;
  for (int v = 19247; v <= 21450; ++v) options.jaw.jaw_reference.push_back(v);
  for (int v = 17039; v <= 19246; ++v) options.jaw.head_reference.push_back(v);
  return options;
}

BuildResult build_weights(const PolygonMesh& target, const MarkerLayout& layout,
                          const RigBuildOptions& options) {
  const std::string who = "build_weights: ";
  const Clock::time_point start = Clock::now();
  layout.check(target.vertex_count());
  if (options.smoothing_iterations < 0) {
    throw InvalidInputError(who + "smoothing_iterations " +
                            std::to_string(options.smoothing_iterations) + " must be >= 0");
  }
  for (const PartRule& rule : options.parts) {
    if (rule.follow == PartFollow::marker && layout.marker_index(rule.marker) < 0) {
      throw InvalidInputError(who + "part rule " + std::to_string(rule.first) + "-" +
                              std::to_string(rule.last) + " names unknown marker '" + rule.marker +
                              "'");
    }
  }
  const int key_count = static_cast<int>(layout.markers.size());
  std::vector<int> marker_vertices;
  for (const LayoutMarker& m : layout.markers) marker_vertices.push_back(m.vertex);

  BuildResult result;
  const auto input_count = static_cast<Eigen::Index>(target.vertex_count());

  // Step 1: the skin on the sphere.
  Clock::time_point step = Clock::now();
  const PreparedSurface surface = prepare_surface(target, marker_vertices, options.surface);
  result.timings.prepare = seconds_since(step);
  step = Clock::now();
  const SphericalParameterization sphere =
      spherical_parameterization(surface.V, surface.F, options.sphere);
  result.folded = folded_triangle_count(sphere.sphere, surface.F);
  result.sphere_iterations = sphere.sweeps;
  result.timings.parameterize = seconds_since(step);

  // Steps 2–3: key mesh, eq. (4) and (5) for every surface vertex.
  step = Clock::now();
  std::vector<int> key_vertex(static_cast<std::size_t>(key_count));  // surface numbering
  Vertices K(key_count, 3);
  for (int k = 0; k < key_count; ++k) {
    key_vertex[static_cast<std::size_t>(k)] =
        surface
            .surface_vertex[static_cast<std::size_t>(marker_vertices[static_cast<std::size_t>(k)])];
    K.row(k) = sphere.sphere.row(key_vertex[static_cast<std::size_t>(k)]);
  }
  Triangles T;
  if (layout.key_triangles.empty()) {
    // No key mesh given: the markers on the sphere, Delaunay, pruned to the face.
    T = automatic_key_mesh(K, layout, options.key_mesh);
  } else {
    const auto key_triangles = layout.key_triangle_indices();
    T.resize(static_cast<Eigen::Index>(key_triangles.size()), 3);
    for (std::size_t t = 0; t < key_triangles.size(); ++t) {
      for (int c = 0; c < 3; ++c)
        T(static_cast<Eigen::Index>(t), c) = key_triangles[t][static_cast<std::size_t>(c)];
    }
  }
  result.key_triangles = T;
  const KeyMeshLocator locator(K, T);
  const std::vector<BandWeights> band = transition_band(sphere.sphere, locator, options.band);
  const Eigen::Index surface_count = surface.V.rows();
  RowMatrix R = RowMatrix::Zero(surface_count, key_count);
  Eigen::VectorXd total(surface_count);
  for (Eigen::Index i = 0; i < surface_count; ++i) {
    const BandWeights& b = band[static_cast<std::size_t>(i)];
    for (int c = 0; c < b.count; ++c) {
      R(i, b.keys[static_cast<std::size_t>(c)].key) += b.keys[static_cast<std::size_t>(c)].weight;
    }
    total(i) = R.row(i).sum();
  }
  std::vector<std::uint8_t> is_key(static_cast<std::size_t>(surface_count), 0);
  for (int k = 0; k < key_count; ++k) {
    const int s = key_vertex[static_cast<std::size_t>(k)];
    is_key[static_cast<std::size_t>(s)] = 1;
    R.row(s).setZero();
    R(s, k) = 1.0;
    total(s) = 1.0;
  }
  result.timings.locate = seconds_since(step);

  // Step 6: the lips, on the skin triangles only (the mouth stays open).
  step = Clock::now();
  const Triangles skin_F = surface.F.topRows(surface.skin_triangle_count);
  const VertexAdjacency adjacency =
      vertex_adjacency(skin_F, static_cast<std::size_t>(surface_count));
  std::vector<LipSide> surface_side(static_cast<std::size_t>(surface_count), LipSide::Upper);
  std::vector<std::uint8_t> surface_reached(static_cast<std::size_t>(surface_count), 0);
  LipMasks masks;
  masks.mask.assign(static_cast<std::size_t>(surface_count), Mask::none);
  if (options.apply_lip_masks) {
    masks.upper_keys = layout.indices(layout.upper_lip);
    masks.lower_keys = layout.indices(layout.lower_lip);
    const int right = layout.marker_index(layout.mouth_corners[0]);
    const int left = layout.marker_index(layout.mouth_corners[1]);
    if (masks.upper_keys.empty() || masks.lower_keys.empty() || right < 0 || left < 0) {
      throw InvalidInputError(
          who + "apply_lip_masks needs mouth_corners, upper_lip and lower_lip in layout '" +
          layout.name + "'");
    }
    masks.is_upper_key.assign(static_cast<std::size_t>(key_count), 0);
    masks.is_lower_key.assign(static_cast<std::size_t>(key_count), 0);
    std::vector<int> upper_vertices;
    for (const int k : masks.upper_keys) {
      masks.is_upper_key[static_cast<std::size_t>(k)] = 1;
      upper_vertices.push_back(key_vertex[static_cast<std::size_t>(k)]);
    }
    for (const int k : masks.lower_keys) masks.is_lower_key[static_cast<std::size_t>(k)] = 1;
    const LipLine line = open_mouth_lip_line(
        surface.V, skin_F,
        {key_vertex[static_cast<std::size_t>(right)], key_vertex[static_cast<std::size_t>(left)]},
        upper_vertices.front());
    surface_side = lip_sides(surface.V, adjacency, line, {}, &surface_reached);
    for (Eigen::Index i = 0; i < surface_count; ++i) {
      const auto u = static_cast<std::size_t>(i);
      if (!surface_reached[u] || is_key[u]) continue;
      masks.mask[u] = surface_side[u] == LipSide::Lower ? Mask::lower : Mask::upper;
      if (apply_mask(R, i, total(i), masks, surface.V, key_vertex)) ++result.mask_fallbacks;
    }
  }
  result.timings.lips = seconds_since(step);

  // Step 5: smoothing with eq. (1)'s weights, rows rescaled to their totals.
  step = Clock::now();
  if (options.smoothing_iterations > 0) {
    std::vector<double> w(adjacency.neighbours.size());
    for (Eigen::Index i = 0; i < surface_count; ++i) {
      const auto first = static_cast<std::size_t>(adjacency.offsets[static_cast<std::size_t>(i)]);
      const auto ring = adjacency.of(static_cast<std::size_t>(i));
      for (std::size_t j = 0; j < ring.size(); ++j) {
        w[first + j] = 1.0 / (surface.V.row(i) - surface.V.row(ring[j])).norm();
      }
    }
    RowMatrix next = R;
    for (int sweep = 0; sweep < options.smoothing_iterations; ++sweep) {
      for (Eigen::Index i = 0; i < surface_count; ++i) {
        const auto u = static_cast<std::size_t>(i);
        const auto ring = adjacency.of(u);
        if (is_key[u] || ring.empty() || total(i) <= 0.0) continue;
        const auto first = static_cast<std::size_t>(adjacency.offsets[u]);
        next.row(i).setZero();
        for (std::size_t j = 0; j < ring.size(); ++j) next.row(i) += w[first + j] * R.row(ring[j]);
        const double sum = next.row(i).sum();
        if (sum > 1e-12) {
          next.row(i) *= total(i) / sum;
        } else {
          next.row(i) = R.row(i);  // only unmoved neighbours: keep the band's own row
        }
        if (apply_mask(next, i, total(i), masks, surface.V, key_vertex)) ++result.mask_fallbacks;
      }
      std::swap(R, next);
    }
  }
  result.timings.smooth = seconds_since(step);
  step = Clock::now();
  if (options.biharmonic_inside) {
    result.mask_fallbacks +=
        refine_inside_biharmonic(R, surface.V, skin_F, band, is_key, masks, key_vertex);
  }
  result.timings.refine = seconds_since(step);

  // Step 7: every input vertex's row.
  step = Clock::now();
  result.vertex_class.assign(static_cast<std::size_t>(input_count), VertexClass::unmoved);
  result.row_source.assign(static_cast<std::size_t>(input_count), RowSource::nearest_skin);
  result.source_vertex.assign(static_cast<std::size_t>(input_count), -1);
  result.lip_side.assign(static_cast<std::size_t>(input_count), LipSide::Upper);
  result.lip_reached.assign(static_cast<std::size_t>(input_count), 0);
  result.sphere = Vertices::Constant(input_count, 3, std::numeric_limits<double>::quiet_NaN());
  std::vector<int> skin_inputs;  // input vertices on the skin
  for (Eigen::Index v = 0; v < input_count; ++v) {
    const int s = surface.surface_vertex[static_cast<std::size_t>(v)];
    if (s < 0 || surface.is_cap_vertex(s)) continue;
    const auto u = static_cast<std::size_t>(v);
    skin_inputs.push_back(static_cast<int>(v));
    result.vertex_class[u] = band[static_cast<std::size_t>(s)].vertex_class;
    result.row_source[u] =
        is_key[static_cast<std::size_t>(s)] ? RowSource::marker : RowSource::skin;
    result.lip_side[u] = surface_side[static_cast<std::size_t>(s)];
    result.lip_reached[u] = surface_reached[static_cast<std::size_t>(s)];
    result.sphere.row(v) = sphere.sphere.row(s);
  }
  const auto rule_of = [&](Eigen::Index v) -> const PartRule* {
    for (const PartRule& rule : options.parts) {
      if (rule.holds(static_cast<int>(v))) return &rule;
    }
    return nullptr;
  };
  // The jaw's vertices: every PartFollow::jaw vertex, and the jaw_or_still vertices
  // that JawOptions' reference parts give to the jaw.
  std::vector<int> jaw_index(static_cast<std::size_t>(input_count), -1);  // row of jaw
  std::vector<int> jaw_vertices;
  {
    std::vector<std::vector<int>> parts(options.parts.size());
    for (Eigen::Index v = 0; v < input_count; ++v) {
      const int s = surface.surface_vertex[static_cast<std::size_t>(v)];
      if (s >= 0 && !surface.is_cap_vertex(s)) continue;
      const PartRule* rule = rule_of(v);
      if (rule == nullptr) continue;
      if (rule->follow == PartFollow::jaw) {
        jaw_index[static_cast<std::size_t>(v)] = static_cast<int>(jaw_vertices.size());
        jaw_vertices.push_back(static_cast<int>(v));
      } else if (rule->follow == PartFollow::jaw_or_still) {
        parts[static_cast<std::size_t>(rule - options.parts.data())].push_back(static_cast<int>(v));
      }
    }
    for (const std::vector<int>& part : parts) {
      if (part.empty()) continue;
      const std::vector<std::uint8_t> label = jaw_labels(target, options.jaw, part);
      for (std::size_t i = 0; i < part.size(); ++i) {
        if (!label[i]) continue;
        jaw_index[static_cast<std::size_t>(part[i])] = static_cast<int>(jaw_vertices.size());
        jaw_vertices.push_back(part[i]);
      }
    }
  }
  const RowMatrix jaw =
      jaw_vertices.empty() ? RowMatrix() : jaw_rows(target.V, layout, options.jaw, jaw_vertices);
  // PartFollow::connected_skin: every off-skin vertex's nearest skin vertex along the
  // mesh's edges, −1 where no path reaches.
  std::vector<int> connected_source(static_cast<std::size_t>(input_count), -1);
  if (std::any_of(options.parts.begin(), options.parts.end(),
                  [](const PartRule& rule) { return rule.follow == PartFollow::connected_skin; })) {
    connected_source =
        nearest_source_along_edges(target.V, vertex_adjacency(target), skin_inputs).source;
  }
  std::vector<Eigen::Triplet<double>> entries;
  const auto add_row = [&](Eigen::Index v, Eigen::Index s) {
    for (Eigen::Index k = 0; k < key_count; ++k) {
      if (R(s, k) != 0.0) entries.emplace_back(static_cast<int>(v), static_cast<int>(k), R(s, k));
    }
  };
  for (Eigen::Index v = 0; v < input_count; ++v) {
    const auto u = static_cast<std::size_t>(v);
    const int s = surface.surface_vertex[u];
    if (s >= 0 && !surface.is_cap_vertex(s)) {
      add_row(v, s);
      continue;
    }
    const PartRule* rule = rule_of(v);
    const PartFollow follow = rule ? rule->follow : PartFollow::nearest_skin;
    if (jaw_index[u] >= 0) {
      result.row_source[u] = RowSource::jaw;
      const Eigen::Index r = jaw_index[u];
      for (Eigen::Index k = 0; k < key_count; ++k) {
        if (jaw(r, k) != 0.0)
          entries.emplace_back(static_cast<int>(v), static_cast<int>(k), jaw(r, k));
      }
    } else if (follow == PartFollow::still || follow == PartFollow::jaw_or_still) {
      result.row_source[u] = RowSource::still;
    } else if (follow == PartFollow::marker) {
      result.row_source[u] = RowSource::part_marker;
      entries.emplace_back(static_cast<int>(v), layout.marker_index(rule->marker), 1.0);
    } else {
      int best = follow == PartFollow::connected_skin ? connected_source[u] : -1;
      double best_d = best >= 0 ? 0.0 : std::numeric_limits<double>::infinity();
      for (const int c : best >= 0 ? std::span<const int>() : std::span<const int>(skin_inputs)) {
        const double d = (target.V.row(v) - target.V.row(c)).squaredNorm();
        if (d < best_d) best_d = d, best = c;
      }
      result.source_vertex[u] = best;
      if (best >= 0) add_row(v, surface.surface_vertex[static_cast<std::size_t>(best)]);
    }
  }
  result.W.resize(input_count, key_count);
  result.W.setFromTriplets(entries.begin(), entries.end());
  result.timings.parts = seconds_since(step);
  result.timings.total = seconds_since(start);
  return result;
}

}  // namespace facerelay
