#include "core/surface_preparation.h"

#include <algorithm>
#include <string>

#include "core/errors.h"
#include "core/mesh_topology.h"

namespace facerelay {
namespace {

// The part that carries the markers, or the part with the most faces when there are none.
int skin_part(const PolygonMesh& mesh, const ConnectedComponents& parts,
              std::span<const int> marker_vertices) {
  std::vector<int> faces_per_part(static_cast<std::size_t>(parts.count), 0);
  for (std::size_t f = 0; f < mesh.face_count(); ++f) ++faces_per_part[parts.component[mesh.face(f)[0]]];
  if (marker_vertices.empty()) {
    auto most = std::max_element(faces_per_part.begin(), faces_per_part.end());
    if (most == faces_per_part.end() || *most == 0)
      throw InvalidInputError("prepare_surface: the mesh has no faces");
    return static_cast<int>(most - faces_per_part.begin());
  }
  int part = -1;
  int first_marker = -1;
  for (int v : marker_vertices) {
    if (v < 0 || static_cast<std::size_t>(v) >= mesh.vertex_count())
      throw InvalidInputError("prepare_surface: marker vertex " + std::to_string(v) +
                              " outside 0.." + std::to_string(mesh.vertex_count() - 1));
    const int p = parts.component[v];
    if (faces_per_part[p] == 0)
      throw InvalidInputError("prepare_surface: marker vertex " + std::to_string(v) +
                              " is used by no face");
    if (part < 0) {
      part = p;
      first_marker = v;
    } else if (p != part) {
      throw InvalidInputError("prepare_surface: markers on different parts: vertex " +
                              std::to_string(first_marker) + " and vertex " + std::to_string(v) +
                              " are not connected by faces");
    }
  }
  return part;
}

}  // namespace

bool PreparedSurface::is_closed() const {
  return std::none_of(caps.begin(), caps.end(), [](HoleCap c) { return c == HoleCap::open; });
}

PreparedSurface prepare_surface(const PolygonMesh& input, std::span<const int> marker_vertices,
                                const SurfacePreparationOptions& options) {
  // Without the excluded vertices' faces; `kept_face` maps the faces back to the input.
  PolygonMesh filtered;
  std::vector<int> kept_face;
  const bool has_exclusions = !options.excluded_vertices.empty();
  if (has_exclusions) {
    std::vector<char> excluded(input.vertex_count(), 0);
    for (int v : options.excluded_vertices) {
      if (v < 0 || static_cast<std::size_t>(v) >= input.vertex_count())
        throw InvalidInputError("prepare_surface: excluded vertex " + std::to_string(v) + " outside 0.." +
                                std::to_string(input.vertex_count() - 1));
      excluded[v] = 1;
    }
    for (int v : marker_vertices)
      if (v >= 0 && static_cast<std::size_t>(v) < input.vertex_count() && excluded[v])
        throw InvalidInputError("prepare_surface: marker vertex " + std::to_string(v) + " is excluded");
    filtered.V = input.V;
    for (std::size_t f = 0; f < input.face_count(); ++f) {
      auto corners = input.face(f);
      if (std::none_of(corners.begin(), corners.end(), [&](int v) { return v >= 0 && static_cast<std::size_t>(v) < input.vertex_count() && excluded[v]; })) {
        filtered.add_face(corners);
        kept_face.push_back(static_cast<int>(f));
      }
    }
  }
  const PolygonMesh& mesh = has_exclusions ? filtered : input;
  const ConnectedComponents parts = connected_components(mesh);
  const SubMesh skin = extract_part(mesh, parts, skin_part(mesh, parts, marker_vertices));
  const Triangulation triangulation = triangulate(skin.mesh);

  // Check the skin in the input's numbering, so that the message names the rig's vertices.
  {
    Triangles F_input = triangulation.F;
    for (Eigen::Index i = 0; i < F_input.size(); ++i) F_input.data()[i] = skin.old_vertex[F_input.data()[i]];
    check_manifold(F_input, "prepare_surface: skin");
  }

  PreparedSurface result;
  result.skin_vertex_count = static_cast<int>(skin.mesh.vertex_count());
  result.skin_triangle_count = static_cast<int>(triangulation.F.rows());
  result.input_vertex = skin.old_vertex;
  result.surface_vertex = skin.new_vertex;
  result.source_face.reserve(triangulation.source_face.size());
  for (int f : triangulation.source_face)
    result.source_face.push_back(has_exclusions ? kept_face[skin.old_face[f]] : skin.old_face[f]);
  result.holes = boundary_loops(triangulation.F);
  result.caps.assign(result.holes.size(), options.default_cap);
  result.cap_centre.assign(result.holes.size(), -1);

  for (const HoleRequest& request : options.requests) {
    const bool in_range = request.vertex >= 0 && static_cast<std::size_t>(request.vertex) < mesh.vertex_count();
    const int v = in_range ? skin.new_vertex[request.vertex] : -1;
    std::size_t hole = result.holes.size();
    for (std::size_t k = 0; v >= 0 && k < result.holes.size(); ++k)
      if (std::find(result.holes[k].begin(), result.holes[k].end(), v) != result.holes[k].end()) hole = k;
    if (hole == result.holes.size())
      throw InvalidInputError("prepare_surface: hole request names vertex " +
                              std::to_string(request.vertex) + ", which is on no hole of the skin");
    result.caps[hole] = request.cap;
  }

  // Caps. A boundary loop a→b→… is traversed by the skin's faces, so a cap triangle
  // must traverse each loop edge backwards (b→a) to continue the orientation.
  std::vector<Eigen::RowVector3d> centres;
  std::vector<Eigen::RowVector3i> cap_triangles;
  for (std::size_t k = 0; k < result.holes.size(); ++k) {
    const std::vector<int>& loop = result.holes[k];
    const std::size_t n = loop.size();
    if (result.caps[k] == HoleCap::centre_fan) {
      Eigen::RowVector3d centre = Eigen::RowVector3d::Zero();
      for (int v : loop) centre += skin.mesh.V.row(v);
      centre /= static_cast<double>(n);
      const int c = result.skin_vertex_count + static_cast<int>(centres.size());
      centres.push_back(centre);
      result.cap_centre[k] = c;
      for (std::size_t i = 0; i < n; ++i) cap_triangles.emplace_back(loop[(i + 1) % n], loop[i], c);
    } else if (result.caps[k] == HoleCap::loop_fan) {
      for (std::size_t i = 1; i + 1 < n; ++i) cap_triangles.emplace_back(loop[0], loop[i + 1], loop[i]);
    }
  }

  const Eigen::Index vertex_count = result.skin_vertex_count + static_cast<Eigen::Index>(centres.size());
  result.V.resize(vertex_count, 3);
  result.V.topRows(result.skin_vertex_count) = skin.mesh.V;
  for (std::size_t c = 0; c < centres.size(); ++c)
    result.V.row(result.skin_vertex_count + static_cast<Eigen::Index>(c)) = centres[c];
  result.input_vertex.resize(static_cast<std::size_t>(vertex_count), -1);
  result.F.resize(result.skin_triangle_count + static_cast<Eigen::Index>(cap_triangles.size()), 3);
  result.F.topRows(result.skin_triangle_count) = triangulation.F;
  for (std::size_t t = 0; t < cap_triangles.size(); ++t)
    result.F.row(result.skin_triangle_count + static_cast<Eigen::Index>(t)) = cap_triangles[t];
  result.source_face.resize(static_cast<std::size_t>(result.F.rows()), -1);

  check_manifold(result.F, "prepare_surface: capped skin (vertices numbered skin first, then cap centres)");
  const int open = static_cast<int>(std::count(result.caps.begin(), result.caps.end(), HoleCap::open));
  const int chi = euler_characteristic(result.F, static_cast<std::size_t>(vertex_count));
  if (chi != 2 - open) {
    const int twice_genus = 2 - open - chi;
    throw InvalidInputError("prepare_surface: the skin is not a sphere with holes: Euler characteristic " +
                            std::to_string(chi) + " after capping " +
                            std::to_string(result.holes.size() - static_cast<std::size_t>(open)) + " of " +
                            std::to_string(result.holes.size()) + " holes, expected " +
                            std::to_string(2 - open) + " (genus " +
                            (twice_genus % 2 == 0 ? std::to_string(twice_genus / 2)
                                                  : std::to_string(twice_genus) + "/2") +
                            ")");
  }
  return result;
}

}  // namespace facerelay
