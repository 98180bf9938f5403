#include "core/drawable_mesh.h"

#include <cmath>
#include <limits>

#include "core/errors.h"

namespace facerelay {
namespace {

[[noreturn]] void fail(const std::string& what, const std::string& message) {
  throw InvalidInputError(what + ": " + message);
}

bool all_finite(std::span<const float> values) {
  for (const float x : values) {
    if (!std::isfinite(x)) return false;
  }
  return true;
}

}  // namespace

void DrawableMesh::check(const std::string& what) const {
  if (triangles.size() % 3 != 0) {
    fail(what, "drawable mesh has " + std::to_string(triangles.size()) +
                   " triangle indices, not a multiple of 3");
  }
  for (std::size_t i = 0; i < triangles.size(); ++i) {
    if (triangles[i] >= vertex_count) {
      fail(what, "drawable mesh triangle " + std::to_string(i / 3) + " names vertex " +
                     std::to_string(triangles[i]) + ", outside 0…" + std::to_string(vertex_count) +
                     "−1");
    }
  }
  if (!normals.empty() && normals.size() != 3 * static_cast<std::size_t>(vertex_count)) {
    fail(what, "drawable mesh has " + std::to_string(normals.size()) + " normal coordinates for " +
                   std::to_string(vertex_count) + " vertices (want 0 or 3 per vertex)");
  }
  if (!all_finite(normals)) fail(what, "a drawable mesh normal is not finite");
  const std::size_t T = triangle_count();
  if (!corner_uvs.empty() && corner_uvs.size() != 6 * T) {
    fail(what, "drawable mesh has " + std::to_string(corner_uvs.size()) + " corner UV values for " +
                   std::to_string(T) + " triangles (want 0 or 6 per triangle)");
  }
  if (!all_finite(corner_uvs)) fail(what, "a drawable mesh UV is not finite");
  std::uint64_t next = 0;
  for (const DrawablePart& part : parts) {
    if (part.first_triangle != next) {
      fail(what, "drawable mesh part '" + part.name + "' starts at triangle " +
                     std::to_string(part.first_triangle) + ", want " + std::to_string(next));
    }
    next += part.triangle_count;
  }
  if (next != T) {
    fail(what, "drawable mesh parts cover " + std::to_string(next) + " of " + std::to_string(T) +
                   " triangles");
  }
}

DrawableMesh drawable_mesh(const PolygonMesh& mesh, const MeshAttributes& attributes) {
  const std::string what = "drawable_mesh";
  const std::size_t F = mesh.face_count();
  const std::size_t V = mesh.vertex_count();
  if (!attributes.corner_uvs.empty() && attributes.corner_uvs.size() != 2 * mesh.corners.size()) {
    fail(what, std::to_string(attributes.corner_uvs.size()) + " UV values for " +
                   std::to_string(mesh.corners.size()) + " corners (want 2 per corner)");
  }
  if (!attributes.normals.empty() && attributes.normals.size() != 3 * V) {
    fail(what, std::to_string(attributes.normals.size()) + " normal coordinates for " +
                   std::to_string(V) + " vertices (want 3 per vertex)");
  }
  if (!attributes.face_parts.empty() && attributes.face_parts.size() != F) {
    fail(what, std::to_string(attributes.face_parts.size()) + " face parts for " +
                   std::to_string(F) + " faces");
  }
  std::size_t T = 0;
  for (std::size_t f = 0; f < F; ++f) {
    const std::size_t n = mesh.face(f).size();
    if (n < 3) fail(what, "face " + std::to_string(f) + " has " + std::to_string(n) + " corners");
    T += n - 2;
  }
  if (T > std::numeric_limits<std::uint32_t>::max() ||
      V > std::numeric_limits<std::uint32_t>::max()) {
    fail(what, std::to_string(T) + " triangles of " + std::to_string(V) +
                   " vertices, more than a 32-bit index counts");
  }

  DrawableMesh out;
  out.vertex_count = static_cast<std::uint32_t>(V);
  out.normals = attributes.normals;
  out.triangles.reserve(3 * T);
  const bool has_uvs = !attributes.corner_uvs.empty();
  if (has_uvs) out.corner_uvs.reserve(6 * T);
  const auto add_corner = [&](std::size_t corner) {
    out.triangles.push_back(static_cast<std::uint32_t>(mesh.corners[corner]));
    if (has_uvs) {
      out.corner_uvs.push_back(attributes.corner_uvs[2 * corner]);
      out.corner_uvs.push_back(attributes.corner_uvs[2 * corner + 1]);
    }
  };
  for (std::size_t f = 0; f < F; ++f) {
    const std::size_t first = static_cast<std::size_t>(mesh.offsets[f]);
    const std::size_t n = mesh.face(f).size();
    std::string name;
    if (!attributes.face_parts.empty()) {
      const std::uint32_t p = attributes.face_parts[f];
      if (p >= attributes.part_names.size()) {
        fail(what, "face " + std::to_string(f) + " names part " + std::to_string(p) + " of " +
                       std::to_string(attributes.part_names.size()));
      }
      name = attributes.part_names[p];
    }
    const auto start = static_cast<std::uint32_t>(out.triangles.size() / 3);
    if (out.parts.empty() || out.parts.back().name != name) {
      out.parts.push_back({name, start, 0});
    }
    for (std::size_t i = 1; i + 1 < n; ++i) {
      add_corner(first);
      add_corner(first + i);
      add_corner(first + i + 1);
    }
    out.parts.back().triangle_count += static_cast<std::uint32_t>(n - 2);
  }
  if (out.parts.empty()) out.parts.push_back({"", 0, 0});
  out.check(what);
  return out;
}

std::string drawable_mesh_summary(const DrawableMesh& mesh, std::size_t max_parts) {
  std::string s = std::to_string(mesh.triangle_count()) + " triangles, UVs " +
                  (mesh.corner_uvs.empty() ? "no" : "yes") + ", normals " +
                  (mesh.normals.empty() ? "no" : "yes") + ", " + std::to_string(mesh.parts.size()) +
                  (mesh.parts.size() == 1 ? " part:" : " parts:");
  for (std::size_t i = 0; i < mesh.parts.size() && i < max_parts; ++i) {
    const DrawablePart& p = mesh.parts[i];
    s += (i == 0 ? " " : ", ") + (p.name.empty() ? std::string("\"\"") : p.name) + " " +
         std::to_string(p.triangle_count);
  }
  if (mesh.parts.size() > max_parts) {
    s += ", … (" + std::to_string(mesh.parts.size() - max_parts) + " more)";
  }
  return s;
}

}  // namespace facerelay
