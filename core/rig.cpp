#include "core/rig.h"

#include <cmath>
#include <sstream>
#include <utility>

#include "core/errors.h"

namespace facerelay {
namespace {

[[noreturn]] void fail(const std::string& what, const std::string& message) {
  throw InvalidInputError(what + ": " + message);
}

template <typename Matrix>
bool same_matrix(const Matrix& a, const Matrix& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && (a.size() == 0 || a == b);
}

}  // namespace

void Rig::check(const std::string& what) const {
  const std::size_t K = marker_names.size();
  const std::size_t V = vertex_count;
  if (marker_vertices.size() != K) {
    fail(what, std::to_string(marker_vertices.size()) + " marker vertices for " +
                   std::to_string(K) + " marker names");
  }
  for (std::size_t k = 0; k < K; ++k) {
    if (marker_vertices[k] < 0 || static_cast<std::size_t>(marker_vertices[k]) >= V) {
      fail(what, "marker " + marker_names[k] + " on vertex " + std::to_string(marker_vertices[k]) +
                     ", outside 0…" + std::to_string(V) + "−1");
    }
  }
  for (const int m : rigid_markers) {
    if (m < 0 || static_cast<std::size_t>(m) >= K) {
      fail(what,
           "rigid marker index " + std::to_string(m) + " outside 0…" + std::to_string(K) + "−1");
    }
  }
  for (Eigen::Index t = 0; t < key_triangles.rows(); ++t) {
    for (int c = 0; c < 3; ++c) {
      const int m = key_triangles(t, c);
      if (m < 0 || static_cast<std::size_t>(m) >= K) {
        fail(what, "key triangle " + std::to_string(t) + " names marker index " +
                       std::to_string(m) + ", outside 0…" + std::to_string(K) + "−1");
      }
    }
  }
  if (rest.size() != 3 * V) {
    fail(what, std::to_string(rest.size()) + " rest coordinates for " + std::to_string(V) +
                   " vertices (want 3 per vertex)");
  }
  for (std::size_t i = 0; i < rest.size(); ++i) {
    if (!std::isfinite(rest[i]))
      fail(what, "rest coordinate " + std::to_string(i) + " is not finite");
  }
  if (static_cast<std::size_t>(key_rest.rows()) != K) {
    fail(what, std::to_string(key_rest.rows()) + " key rest positions for " + std::to_string(K) +
                   " markers");
  }
  if (!key_rest.allFinite()) fail(what, "a key rest position is not finite");
  if (W.rows != V || W.cols != K) {
    fail(what, "W is " + std::to_string(W.rows) + " by " + std::to_string(W.cols) + ", want " +
                   std::to_string(V) + " by " + std::to_string(K));
  }
  if (W.row_offsets.size() != static_cast<std::size_t>(W.rows) + 1 || W.row_offsets.front() != 0 ||
      W.row_offsets.back() != W.weight.size() || W.key.size() != W.weight.size()) {
    fail(what, "W's row offsets (" + std::to_string(W.row_offsets.size()) + "), keys (" +
                   std::to_string(W.key.size()) + ") and weights (" +
                   std::to_string(W.weight.size()) + ") do not agree");
  }
  for (std::size_t r = 0; r + 1 < W.row_offsets.size(); ++r) {
    if (W.row_offsets[r + 1] < W.row_offsets[r]) {
      fail(what, "W's row offsets decrease at row " + std::to_string(r));
    }
  }
  for (std::size_t e = 0; e < W.weight.size(); ++e) {
    if (W.key[e] >= K) {
      fail(what, "W entry " + std::to_string(e) + " has column " + std::to_string(W.key[e]) +
                     ", outside 0…" + std::to_string(K) + "−1");
    }
    if (!std::isfinite(W.weight[e])) fail(what, "W entry " + std::to_string(e) + " is not finite");
  }
  correction.check(what, vertex_count, static_cast<std::uint32_t>(K));
  if (mesh) {
    if (mesh->vertex_count != V) {
      fail(what, "drawable mesh of " + std::to_string(mesh->vertex_count) +
                     " vertices, the rig has " + std::to_string(V));
    }
    mesh->check(what);
  }
  if (shapes) shapes->check(what, vertex_count);
}

bool operator==(const RigMetadata& a, const RigMetadata& b) {
  const RigBuildTimings& s = a.timings;
  const RigBuildTimings& t = b.timings;
  return a.folded == b.folded && a.sphere_iterations == b.sphere_iterations &&
         a.mask_fallbacks == b.mask_fallbacks && s.prepare == t.prepare &&
         s.parameterize == t.parameterize && s.locate == t.locate && s.lips == t.lips &&
         s.smooth == t.smooth && s.parts == t.parts && s.total == t.total && a.options == b.options;
}

bool operator==(const Rig& a, const Rig& b) {
  return a.name == b.name && a.marker_names == b.marker_names &&
         a.marker_vertices == b.marker_vertices && a.rigid_markers == b.rigid_markers &&
         same_matrix(a.key_triangles, b.key_triangles) && a.vertex_count == b.vertex_count &&
         a.units == b.units && a.rest == b.rest && same_matrix(a.key_rest, b.key_rest) &&
         a.W == b.W && a.correction == b.correction && a.metadata == b.metadata &&
         a.mesh == b.mesh && a.shapes == b.shapes;
}

std::string rig_build_options_summary(const RigBuildOptions& options) {
  std::ostringstream s;
  s << "excluded_vertices=" << options.surface.excluded_vertices.size()
    << " hole_requests=" << options.surface.requests.size()
    << " sphere_tolerance=" << options.sphere.tolerance
    << " sphere_max_sweeps=" << options.sphere.max_sweeps << " band_width=" << options.band.width
    << " band_width_in_key_edges=" << options.band.width_in_key_edges
    << " smoothing_iterations=" << options.smoothing_iterations
    << " apply_lip_masks=" << (options.apply_lip_masks ? "true" : "false")
    << " part_rules=" << options.parts.size();
  return s.str();
}

Rig make_rig(const PolygonMesh& target, const MarkerLayout& layout, const BuildResult& build,
             std::string name, std::string options_summary, const MeshAttributes& attributes) {
  const std::size_t V = target.vertex_count();
  const std::size_t K = layout.markers.size();
  try {
    layout.check(V);
  } catch (const InvalidInputError& e) {
    fail("make_rig", e.what());
  }
  if (build.key_triangles.rows() == 0)
    fail("make_rig", "the build of layout '" + layout.name + "' has no key triangles");
  if (static_cast<std::size_t>(build.W.rows()) != V ||
      static_cast<std::size_t>(build.W.cols()) != K) {
    fail("make_rig", "W is " + std::to_string(build.W.rows()) + " by " +
                         std::to_string(build.W.cols()) + ", want " + std::to_string(V) + " by " +
                         std::to_string(K));
  }
  Rig rig;
  rig.name = std::move(name);
  rig.vertex_count = static_cast<std::uint32_t>(V);
  rig.key_rest.resize(static_cast<Eigen::Index>(K), 3);
  for (std::size_t k = 0; k < K; ++k) {
    rig.marker_names.push_back(layout.markers[k].name);
    rig.marker_vertices.push_back(layout.markers[k].vertex);
    rig.key_rest.row(static_cast<Eigen::Index>(k)) = target.V.row(layout.markers[k].vertex);
  }
  rig.rigid_markers = layout.indices(layout.rigid);
  rig.key_triangles = build.key_triangles;
  rig.rest.resize(3 * V);
  for (std::size_t v = 0; v < V; ++v) {
    for (int c = 0; c < 3; ++c) {
      rig.rest[3 * v + static_cast<std::size_t>(c)] =
          static_cast<float>(target.V(static_cast<Eigen::Index>(v), c));
    }
  }
  rig.W = weight_matrix(build.W);
  rig.metadata = RigMetadata{.folded = build.folded,
                             .sphere_iterations = build.sphere_iterations,
                             .mask_fallbacks = build.mask_fallbacks,
                             .timings = build.timings,
                             .options = std::move(options_summary)};
  if (target.face_count() > 0) rig.mesh = drawable_mesh(target, attributes);
  rig.check("make_rig");
  return rig;
}

}  // namespace facerelay
