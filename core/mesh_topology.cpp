#include "core/mesh_topology.h"

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <optional>
#include <tuple>
#include <string>
#include <utility>

#include "core/errors.h"

namespace facerelay {
namespace {

// A read-only view of flat faces, so polygon and triangle meshes share one code path.
class FaceView {
 public:
  explicit FaceView(const PolygonMesh& mesh)
      : corners_(mesh.corners.data()), offsets_(mesh.offsets.data()), count_(mesh.face_count()) {}
  explicit FaceView(const Triangles& F)
      : corners_(F.data()), offsets_(nullptr), count_(static_cast<std::size_t>(F.rows())) {}

  std::size_t count() const { return count_; }
  std::span<const int> face(std::size_t f) const {
    if (offsets_ == nullptr) return {corners_ + 3 * f, 3};
    return {corners_ + offsets_[f], static_cast<std::size_t>(offsets_[f + 1] - offsets_[f])};
  }
  // One more than the largest corner index (0 for no faces).
  std::size_t implied_vertex_count() const {
    int largest = -1;
    for (std::size_t f = 0; f < count_; ++f)
      for (int v : face(f)) largest = std::max(largest, v);
    return static_cast<std::size_t>(largest + 1);
  }

 private:
  const int* corners_;
  const int* offsets_;
  std::size_t count_;
};

void check_indices(const FaceView& faces, std::size_t vertex_count, const char* what) {
  for (std::size_t f = 0; f < faces.count(); ++f) {
    for (int v : faces.face(f)) {
      if (v < 0 || static_cast<std::size_t>(v) >= vertex_count) {
        throw InvalidInputError(std::string(what) + ": face " + std::to_string(f) +
                                " has corner " + std::to_string(v) + ", outside 0.." +
                                std::to_string(static_cast<long long>(vertex_count) - 1));
      }
    }
  }
}

void check_non_negative(const FaceView& faces, const char* what) {
  for (std::size_t f = 0; f < faces.count(); ++f)
    for (int v : faces.face(f))
      if (v < 0)
        throw InvalidInputError(std::string(what) + ": face " + std::to_string(f) +
                                " has negative corner " + std::to_string(v));
}

// Disjoint sets with path halving and union by index (the lower root wins, which keeps
// roots at the lowest vertex of each set).
class DisjointSets {
 public:
  explicit DisjointSets(std::size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0); }
  int find(int i) {
    while (parent_[i] != i) {
      parent_[i] = parent_[parent_[i]];
      i = parent_[i];
    }
    return i;
  }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    parent_[a] = b;
  }

 private:
  std::vector<int> parent_;
};

ConnectedComponents components_of(const FaceView& faces, std::size_t vertex_count) {
  DisjointSets sets(vertex_count);
  for (std::size_t f = 0; f < faces.count(); ++f) {
    auto face = faces.face(f);
    for (std::size_t k = 1; k < face.size(); ++k) sets.unite(face[0], face[k]);
  }
  ConnectedComponents result;
  result.component.assign(vertex_count, -1);
  std::vector<int> label_of_root(vertex_count, -1);
  for (std::size_t v = 0; v < vertex_count; ++v) {
    int root = sets.find(static_cast<int>(v));
    if (label_of_root[root] < 0) label_of_root[root] = result.count++;
    result.component[v] = label_of_root[root];
  }
  return result;
}

// One directed face edge a→b, keyed by its undirected vertex pair.
struct HalfEdge {
  int lo, hi;  // the undirected edge, lo < hi
  int from, to;
  int face;
  bool operator<(const HalfEdge& other) const {
    return std::tie(lo, hi, face) < std::tie(other.lo, other.hi, other.face);
  }
};

std::vector<HalfEdge> sorted_half_edges(const FaceView& faces) {
  std::vector<HalfEdge> edges;
  for (std::size_t f = 0; f < faces.count(); ++f) {
    auto face = faces.face(f);
    for (std::size_t k = 0; k < face.size(); ++k) {
      int a = face[k];
      int b = face[(k + 1) % face.size()];
      edges.push_back({std::min(a, b), std::max(a, b), a, b, static_cast<int>(f)});
    }
  }
  std::sort(edges.begin(), edges.end());
  return edges;
}

std::string edge_name(int a, int b) {
  return "edge (" + std::to_string(a) + ", " + std::to_string(b) + ")";
}

// The first reason the faces are not edge-manifold, or nothing.
std::optional<std::string> edge_defect(const FaceView& faces) {
  for (std::size_t f = 0; f < faces.count(); ++f) {
    auto face = faces.face(f);
    std::vector<int> sorted(face.begin(), face.end());
    std::sort(sorted.begin(), sorted.end());
    auto repeat = std::adjacent_find(sorted.begin(), sorted.end());
    if (repeat != sorted.end())
      return "face " + std::to_string(f) + " uses vertex " + std::to_string(*repeat) + " twice";
  }
  auto edges = sorted_half_edges(faces);
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i;
    while (j < edges.size() && edges[j].lo == edges[i].lo && edges[j].hi == edges[i].hi) ++j;
    if (j - i > 2)
      return edge_name(edges[i].lo, edges[i].hi) + " is used by " + std::to_string(j - i) +
             " faces (" + std::to_string(edges[i].face) + ", " + std::to_string(edges[i + 1].face) +
             ", " + std::to_string(edges[i + 2].face) + ", …)";
    if (j - i == 2 && edges[i].from == edges[i + 1].from)
      return edge_name(edges[i].from, edges[i].to) + " is traversed the same way by faces " +
             std::to_string(edges[i].face) + " and " + std::to_string(edges[i + 1].face) +
             " (inconsistent orientation)";
    i = j;
  }
  return std::nullopt;
}

// The first vertex whose faces form more than one fan, assuming edge-manifold faces.
std::optional<std::string> vertex_defect(const FaceView& faces, std::size_t vertex_count) {
  // For each vertex, the (previous, next) corners of every face around it: the edges of
  // its link. The faces form one fan exactly when the link is connected.
  std::vector<int> start(vertex_count + 1, 0);
  for (std::size_t f = 0; f < faces.count(); ++f)
    for (int v : faces.face(f)) ++start[v + 1];
  std::partial_sum(start.begin(), start.end(), start.begin());
  std::vector<std::pair<int, int>> link(static_cast<std::size_t>(start.back()));
  std::vector<int> fill(start.begin(), start.end() - 1);
  for (std::size_t f = 0; f < faces.count(); ++f) {
    auto face = faces.face(f);
    const std::size_t n = face.size();
    for (std::size_t k = 0; k < n; ++k)
      link[fill[face[k]]++] = {face[(k + n - 1) % n], face[(k + 1) % n]};
  }
  std::vector<int> nodes;
  for (std::size_t v = 0; v < vertex_count; ++v) {
    if (start[v + 1] - start[v] < 2) continue;
    nodes.clear();
    for (int e = start[v]; e < start[v + 1]; ++e) {
      nodes.push_back(link[e].first);
      nodes.push_back(link[e].second);
    }
    std::sort(nodes.begin(), nodes.end());
    nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
    auto local = [&](int w) {
      return static_cast<int>(std::lower_bound(nodes.begin(), nodes.end(), w) - nodes.begin());
    };
    DisjointSets sets(nodes.size());
    for (int e = start[v]; e < start[v + 1]; ++e) sets.unite(local(link[e].first), local(link[e].second));
    int roots = 0;
    for (std::size_t k = 0; k < nodes.size(); ++k) roots += sets.find(static_cast<int>(k)) == static_cast<int>(k);
    if (roots > 1)
      return "vertex " + std::to_string(v) + " joins " + std::to_string(roots) +
             " separate fans of faces (the surface touches itself there)";
  }
  return std::nullopt;
}

std::vector<std::vector<int>> loops_of(const FaceView& faces) {
  auto edges = sorted_half_edges(faces);
  std::vector<std::pair<int, int>> boundary;  // directed a→b, sorted by a
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i;
    while (j < edges.size() && edges[j].lo == edges[i].lo && edges[j].hi == edges[i].hi) ++j;
    if (j - i > 2)
      throw InvalidInputError("boundary_loops: " + edge_name(edges[i].lo, edges[i].hi) +
                              " is used by " + std::to_string(j - i) + " faces");
    if (j - i == 1) boundary.emplace_back(edges[i].from, edges[i].to);
    i = j;
  }
  std::sort(boundary.begin(), boundary.end());
  std::vector<char> used(boundary.size(), 0);
  auto next_unused = [&](int from) -> std::ptrdiff_t {
    auto it = std::lower_bound(boundary.begin(), boundary.end(), std::pair<int, int>{from, -1});
    for (; it != boundary.end() && it->first == from; ++it)
      if (!used[it - boundary.begin()]) return it - boundary.begin();
    return -1;
  };
  std::vector<std::vector<int>> loops;
  for (std::size_t s = 0; s < boundary.size(); ++s) {
    if (used[s]) continue;
    std::vector<int> loop;
    const int first = boundary[s].first;
    std::ptrdiff_t e = static_cast<std::ptrdiff_t>(s);
    while (e >= 0) {
      used[e] = 1;
      loop.push_back(boundary[e].first);
      if (boundary[e].second == first) break;
      e = next_unused(boundary[e].second);
    }
    // On an edge-manifold mesh boundary half-edges always chain into cycles; e < 0 would
    // mean a dangling chain, which cannot happen since each vertex has as many incoming
    // as outgoing boundary half-edges.
    loops.push_back(std::move(loop));
  }
  return loops;
}

VertexAdjacency adjacency_of(const FaceView& faces, std::size_t vertex_count) {
  VertexAdjacency result;
  result.offsets.assign(vertex_count + 1, 0);
  for (std::size_t f = 0; f < faces.count(); ++f) {
    auto face = faces.face(f);
    for (int v : face) result.offsets[v + 1] += 2;
  }
  std::partial_sum(result.offsets.begin(), result.offsets.end(), result.offsets.begin());
  std::vector<int> raw(static_cast<std::size_t>(result.offsets.back()));
  std::vector<int> fill(result.offsets.begin(), result.offsets.end() - 1);
  for (std::size_t f = 0; f < faces.count(); ++f) {
    auto face = faces.face(f);
    const std::size_t n = face.size();
    for (std::size_t k = 0; k < n; ++k) {
      raw[fill[face[k]]++] = face[(k + 1) % n];
      raw[fill[face[k]]++] = face[(k + n - 1) % n];
    }
  }
  // Sort and deduplicate each row, compacting in place.
  result.neighbours.clear();
  result.neighbours.reserve(raw.size() / 2);
  int write_start = 0;
  for (std::size_t v = 0; v < vertex_count; ++v) {
    auto begin = raw.begin() + result.offsets[v];
    auto end = raw.begin() + result.offsets[v + 1];
    std::sort(begin, end);
    end = std::unique(begin, end);
    result.neighbours.insert(result.neighbours.end(), begin, end);
    result.offsets[v] = write_start;
    write_start = static_cast<int>(result.neighbours.size());
  }
  result.offsets[vertex_count] = write_start;
  return result;
}

int euler_of(const FaceView& faces, std::size_t vertex_count) {
  auto edges = sorted_half_edges(faces);
  std::size_t edge_count = 0;
  for (std::size_t i = 0; i < edges.size(); ++i)
    if (i == 0 || edges[i].lo != edges[i - 1].lo || edges[i].hi != edges[i - 1].hi) ++edge_count;
  return static_cast<int>(vertex_count) - static_cast<int>(edge_count) +
         static_cast<int>(faces.count());
}

void check_manifold_of(const FaceView& faces, std::size_t vertex_count, const std::string& what) {
  if (auto defect = edge_defect(faces)) throw InvalidInputError(what + ": not manifold: " + *defect);
  if (auto defect = vertex_defect(faces, vertex_count))
    throw InvalidInputError(what + ": not manifold: " + *defect);
}

}  // namespace

Triangulation triangulate(const PolygonMesh& mesh) {
  FaceView faces(mesh);
  check_indices(faces, mesh.vertex_count(), "triangulate");
  Triangulation result;
  std::size_t triangle_count = 0;
  for (std::size_t f = 0; f < faces.count(); ++f) triangle_count += faces.face(f).size() - 2;
  result.F.resize(static_cast<Eigen::Index>(triangle_count), 3);
  result.source_face.reserve(triangle_count);
  Eigen::Index row = 0;
  auto emit = [&](int a, int b, int c, std::size_t f) {
    result.F.row(row++) << a, b, c;
    result.source_face.push_back(static_cast<int>(f));
  };
  auto distance = [&](int a, int b) { return (mesh.V.row(a) - mesh.V.row(b)).squaredNorm(); };
  std::vector<int> polygon;
  for (std::size_t f = 0; f < faces.count(); ++f) {
    auto face = faces.face(f);
    if (face.size() < 3)
      throw InvalidInputError("triangulate: face " + std::to_string(f) + " has " +
                              std::to_string(face.size()) + " corners");
    polygon.assign(face.begin(), face.end());
    // Remove, one by one, the corner whose closing diagonal (previous, next) is shortest.
    while (polygon.size() > 3) {
      const std::size_t n = polygon.size();
      std::size_t best = 0;
      double best_length = distance(polygon[n - 1], polygon[1]);
      for (std::size_t k = 1; k < n; ++k) {
        double length = distance(polygon[k - 1], polygon[(k + 1) % n]);
        if (length < best_length) {
          best_length = length;
          best = k;
        }
      }
      emit(polygon[(best + n - 1) % n], polygon[best], polygon[(best + 1) % n], f);
      polygon.erase(polygon.begin() + static_cast<std::ptrdiff_t>(best));
    }
    emit(polygon[0], polygon[1], polygon[2], f);
  }
  return result;
}

ConnectedComponents connected_components(const PolygonMesh& mesh) {
  FaceView faces(mesh);
  check_indices(faces, mesh.vertex_count(), "connected_components");
  return components_of(faces, mesh.vertex_count());
}

ConnectedComponents connected_components(const Triangles& F, std::size_t vertex_count) {
  FaceView faces(F);
  check_indices(faces, vertex_count, "connected_components");
  return components_of(faces, vertex_count);
}

std::vector<std::vector<int>> boundary_loops(const PolygonMesh& mesh) {
  FaceView faces(mesh);
  check_non_negative(faces, "boundary_loops");
  return loops_of(faces);
}

std::vector<std::vector<int>> boundary_loops(const Triangles& F) {
  FaceView faces(F);
  check_non_negative(faces, "boundary_loops");
  return loops_of(faces);
}

VertexAdjacency vertex_adjacency(const PolygonMesh& mesh) {
  FaceView faces(mesh);
  check_indices(faces, mesh.vertex_count(), "vertex_adjacency");
  return adjacency_of(faces, mesh.vertex_count());
}

VertexAdjacency vertex_adjacency(const Triangles& F, std::size_t vertex_count) {
  FaceView faces(F);
  check_indices(faces, vertex_count, "vertex_adjacency");
  return adjacency_of(faces, vertex_count);
}

bool is_edge_manifold(const PolygonMesh& mesh) { return !edge_defect(FaceView(mesh)); }
bool is_edge_manifold(const Triangles& F) { return !edge_defect(FaceView(F)); }

bool is_manifold(const PolygonMesh& mesh) {
  FaceView faces(mesh);
  check_non_negative(faces, "is_manifold");
  return !edge_defect(faces) && !vertex_defect(faces, faces.implied_vertex_count());
}

bool is_manifold(const Triangles& F) {
  FaceView faces(F);
  check_non_negative(faces, "is_manifold");
  return !edge_defect(faces) && !vertex_defect(faces, faces.implied_vertex_count());
}

void check_manifold(const PolygonMesh& mesh, const std::string& what) {
  FaceView faces(mesh);
  check_non_negative(faces, what.c_str());
  check_manifold_of(faces, faces.implied_vertex_count(), what);
}

void check_manifold(const Triangles& F, const std::string& what) {
  FaceView faces(F);
  check_non_negative(faces, what.c_str());
  check_manifold_of(faces, faces.implied_vertex_count(), what);
}

int euler_characteristic(const PolygonMesh& mesh) {
  FaceView faces(mesh);
  check_indices(faces, mesh.vertex_count(), "euler_characteristic");
  return euler_of(faces, mesh.vertex_count());
}

int euler_characteristic(const Triangles& F, std::size_t vertex_count) {
  FaceView faces(F);
  check_indices(faces, vertex_count, "euler_characteristic");
  return euler_of(faces, vertex_count);
}

SubMesh submesh(const PolygonMesh& mesh, std::span<const int> faces) {
  const std::size_t face_count = mesh.face_count();
  SubMesh result;
  result.new_vertex.assign(mesh.vertex_count(), -1);
  for (int f : faces) {
    if (f < 0 || static_cast<std::size_t>(f) >= face_count)
      throw InvalidInputError("submesh: face " + std::to_string(f) + " outside 0.." +
                              std::to_string(static_cast<long long>(face_count) - 1));
    for (int v : mesh.face(static_cast<std::size_t>(f))) {
      if (v < 0 || static_cast<std::size_t>(v) >= mesh.vertex_count())
        throw InvalidInputError("submesh: face " + std::to_string(f) + " has corner " +
                                std::to_string(v) + " outside the mesh");
      result.new_vertex[v] = 0;
    }
  }
  for (std::size_t v = 0; v < mesh.vertex_count(); ++v) {
    if (result.new_vertex[v] < 0) continue;
    result.new_vertex[v] = static_cast<int>(result.old_vertex.size());
    result.old_vertex.push_back(static_cast<int>(v));
  }
  result.mesh.V.resize(static_cast<Eigen::Index>(result.old_vertex.size()), 3);
  for (std::size_t k = 0; k < result.old_vertex.size(); ++k)
    result.mesh.V.row(static_cast<Eigen::Index>(k)) = mesh.V.row(result.old_vertex[k]);
  std::vector<int> corners;
  for (int f : faces) {
    corners.clear();
    for (int v : mesh.face(static_cast<std::size_t>(f))) corners.push_back(result.new_vertex[v]);
    result.mesh.add_face(corners);
    result.old_face.push_back(f);
  }
  return result;
}

SubMesh extract_part(const PolygonMesh& mesh, const ConnectedComponents& components,
                     int component) {
  if (component < 0 || component >= components.count)
    throw InvalidInputError("extract_part: part " + std::to_string(component) + " outside 0.." +
                            std::to_string(components.count - 1));
  if (components.component.size() != mesh.vertex_count())
    throw InvalidInputError("extract_part: components label " +
                            std::to_string(components.component.size()) + " vertices, mesh has " +
                            std::to_string(mesh.vertex_count()));
  std::vector<int> faces;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    auto face = mesh.face(f);
    if (!face.empty() && components.component[face[0]] == component) faces.push_back(static_cast<int>(f));
  }
  return submesh(mesh, faces);
}

}  // namespace facerelay
