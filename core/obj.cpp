#include "core/obj.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include <tiny_obj_loader.h>

#include "core/errors.h"

namespace facerelay {
namespace {

std::string file_text(const std::filesystem::path& path, const char* function) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(std::string(function) + ": cannot open '" + path.string() + "'");
  std::string text;
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) throw IoError(std::string(function) + ": cannot read '" + path.string() + "'");
  text.resize(static_cast<std::size_t>(size));
  in.seekg(0, std::ios::beg);
  in.read(text.data(), size);
  if (!in) throw IoError(std::string(function) + ": cannot read '" + path.string() + "'");
  return text;
}

[[noreturn]] void malformed(const char* function, const std::filesystem::path& path,
                            std::size_t line, const std::string& what) {
  std::string message = std::string(function) + ": '" + path.string() + "'";
  if (line > 0) message += " line " + std::to_string(line);
  throw InvalidInputError(message + ": " + what);
}

bool is_blank(char c) { return c == ' ' || c == '\t'; }

/// One pass over the text: the positions of every `v` line and the line number of every
/// `f` statement.
///
/// The positions are parsed here rather than taken from tinyobjloader because its number
/// parser is not correctly rounded: on the ICT kit's 5-decimal values about 40% of the
/// coordinates differ in the last bit from the nearest double, and %.17g output does not
/// read back exactly. std::from_chars is correctly rounded, so write_obj → read_obj
/// keeps every position bit for bit, and read_obj and read_obj_vertices give identical
/// values for identical text (expression deltas against the neutral are exactly zero
/// where the files agree). It is also the fast path: one linear scan, no allocation per
/// line.
struct Scan {
  std::vector<double> xyz;               ///< 3 per vertex, file order
  std::vector<std::size_t> face_lines;   ///< 1-based line of each `f` statement
  std::vector<std::size_t> face_starts;  ///< offset of each `f` statement in the text
  /// Each `usemtl` and `g` statement: its 1-based line and the name it gives.
  std::vector<std::pair<std::size_t, std::string>> materials;
  std::vector<std::pair<std::size_t, std::string>> groups;
};

/// The statement's argument: the text after `keyword` up to the end of the line, without
/// surrounding blanks, or nullopt when the line is not that statement.
std::optional<std::string> statement_argument(const char* q, const char* eol,
                                              std::string_view keyword) {
  const auto n = static_cast<std::size_t>(eol - q);
  if (n < keyword.size() || std::string_view(q, keyword.size()) != keyword) return std::nullopt;
  q += keyword.size();
  if (q < eol && !is_blank(*q) && *q != '\r') return std::nullopt;
  while (q < eol && is_blank(*q)) ++q;
  const char* e = eol;
  while (e > q && (is_blank(e[-1]) || e[-1] == '\r')) --e;
  return std::string(q, e);
}

Scan scan(std::string_view text, const std::filesystem::path& path, const char* function,
          bool want_faces) {
  Scan result;
  result.xyz.reserve(text.size() / 12);
  const char* p = text.data();
  const char* const end = p + text.size();
  std::size_t line = 0;
  while (p < end) {
    ++line;
    const char* eol =
        static_cast<const char*>(std::memchr(p, '\n', static_cast<std::size_t>(end - p)));
    if (eol == nullptr) eol = end;
    const char* q = p;
    while (q < eol && is_blank(*q)) ++q;
    if (q + 1 < eol && q[0] == 'v' && is_blank(q[1])) {
      q += 2;
      for (int k = 0; k < 3; ++k) {
        while (q < eol && is_blank(*q)) ++q;
        if (q < eol && *q == '+') ++q;  // from_chars does not take a leading '+'
        double value = 0.0;
        const auto [next, ec] = std::from_chars(q, eol, value);
        if (ec != std::errc() || (next < eol && !is_blank(*next) && *next != '\r')) {
          malformed(function, path, line, "vertex line needs three numbers");
        }
        result.xyz.push_back(value);
        q = next;
      }
      // Anything after x y z (a w, or a vertex colour extension) is not kept.
    } else if (want_faces && q < eol && q[0] == 'f' &&
               (q + 1 == eol || is_blank(q[1]) || q[1] == '\r')) {
      result.face_lines.push_back(line);
      result.face_starts.push_back(static_cast<std::size_t>(q - text.data()));
    } else if (want_faces && q < eol && (q[0] == 'u' || q[0] == 'g')) {
      if (auto name = statement_argument(q, eol, "usemtl")) {
        result.materials.emplace_back(line, std::move(*name));
      } else if (auto group = statement_argument(q, eol, "g")) {
        result.groups.emplace_back(line, std::move(*group));
      }
    }
    p = eol + 1;
  }
  if (result.xyz.empty()) malformed(function, path, 0, "no vertices");
  return result;
}

Vertices to_vertices(const std::vector<double>& xyz) {
  const auto n = static_cast<Eigen::Index>(xyz.size() / 3);
  return Eigen::Map<const Vertices>(xyz.data(), n, 3);
}

/// The number of corners written on the `f` line that starts at `begin` (tokens after
/// the `f`, up to a comment).
std::size_t corners_on_line(std::string_view text, std::size_t begin) {
  std::size_t stop = text.find('\n', begin);
  if (stop == std::string_view::npos) stop = text.size();
  std::istringstream tokens{std::string(text.substr(begin, stop - begin))};
  std::string token;
  tokens >> token;  // the 'f'
  std::size_t count = 0;
  while (tokens >> token && token[0] != '#') ++count;
  return count;
}

/// The part of each face: the name of the last `usemtl` before it (of the last `g` when
/// the file has no `usemtl`), "" before the first; nothing when the file has neither.
void face_parts(const Scan& scan, MeshAttributes& out) {
  const auto& statements = scan.materials.empty() ? scan.groups : scan.materials;
  out.part_names.clear();
  out.face_parts.clear();
  if (statements.empty()) return;
  std::map<std::string, std::uint32_t> index;
  const auto part = [&](const std::string& name) {
    const auto [it, is_new] =
        index.emplace(name, static_cast<std::uint32_t>(out.part_names.size()));
    if (is_new) out.part_names.push_back(name);
    return it->second;
  };
  std::size_t next = 0;
  std::uint32_t current = 0;
  bool has_current = false;
  out.face_parts.reserve(scan.face_lines.size());
  for (const std::size_t line : scan.face_lines) {
    while (next < statements.size() && statements[next].first < line) {
      current = part(statements[next].second);
      has_current = true;
      ++next;
    }
    out.face_parts.push_back(has_current ? current : part(""));
  }
}

/// Per-vertex unit normals from the corners' `vn` indices: the normalized mean of the
/// normals of a vertex's corners ((0, 0, 0) for a vertex no face uses); empty when a
/// corner has no normal or the file none.
std::vector<float> vertex_normals(const tinyobj::attrib_t& attrib, const std::vector<int>& corners,
                                  const std::vector<int>& normal_indices, std::size_t V) {
  if (attrib.normals.empty() || corners.empty()) return {};
  const std::size_t N = attrib.normals.size() / 3;
  std::vector<double> sum(3 * V, 0.0);
  for (std::size_t c = 0; c < corners.size(); ++c) {
    const int n = normal_indices[c];
    if (n < 0 || static_cast<std::size_t>(n) >= N) return {};
    for (int k = 0; k < 3; ++k) {
      sum[3 * static_cast<std::size_t>(corners[c]) + static_cast<std::size_t>(k)] +=
          attrib.normals[3 * static_cast<std::size_t>(n) + static_cast<std::size_t>(k)];
    }
  }
  std::vector<float> normals(3 * V, 0.0f);
  for (std::size_t v = 0; v < V; ++v) {
    const double length = std::sqrt(sum[3 * v] * sum[3 * v] + sum[3 * v + 1] * sum[3 * v + 1] +
                                    sum[3 * v + 2] * sum[3 * v + 2]);
    if (!(length > 0.0) || !std::isfinite(length)) continue;
    for (std::size_t k = 0; k < 3; ++k)
      normals[3 * v + k] = static_cast<float>(sum[3 * v + k] / length);
  }
  return normals;
}

/// (u, v) per corner from the corners' `vt` indices; empty when a corner has none.
std::vector<float> corner_uvs(const tinyobj::attrib_t& attrib, const std::vector<int>& uv_indices) {
  const std::size_t U = attrib.texcoords.size() / 2;
  if (U == 0 || uv_indices.empty()) return {};
  std::vector<float> uvs;
  uvs.reserve(2 * uv_indices.size());
  for (const int t : uv_indices) {
    if (t < 0 || static_cast<std::size_t>(t) >= U) return {};
    uvs.push_back(static_cast<float>(attrib.texcoords[2 * static_cast<std::size_t>(t)]));
    uvs.push_back(static_cast<float>(attrib.texcoords[2 * static_cast<std::size_t>(t) + 1]));
  }
  return uvs;
}

}  // namespace

PolygonMesh read_obj(const std::filesystem::path& path, MeshAttributes* attributes) {
  constexpr const char* function = "read_obj";
  const std::string text = file_text(path, function);
  Scan positions = scan(text, path, function, true);

  // Faces from tinyobjloader, not triangulated, no materials (a null material reader
  // skips `mtllib`), no vertex colours.
  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> materials;
  std::string warning;
  std::string error;
  std::istringstream stream(text);
  if (!tinyobj::LoadObj(&attrib, &shapes, &materials, &warning, &error, &stream, nullptr,
                        /*triangulate=*/false, /*default_vcols_fallback=*/false)) {
    std::string message = error + warning;
    while (!message.empty() && (message.back() == '\n' || message.back() == ' '))
      message.pop_back();
    malformed(function, path, 0, "tinyobjloader: " + message);
  }

  PolygonMesh mesh;
  mesh.V = to_vertices(positions.xyz);
  const auto vertex_count = static_cast<long long>(mesh.vertex_count());
  if (static_cast<std::size_t>(attrib.vertices.size()) != positions.xyz.size()) {
    malformed(function, path, 0,
              "tinyobjloader read " + std::to_string(attrib.vertices.size() / 3) +
                  " vertices, the line scan " + std::to_string(vertex_count));
  }

  std::size_t face_count = 0;
  std::size_t corner_count = 0;
  for (const auto& shape : shapes) {
    face_count += shape.mesh.num_face_vertices.size();
    corner_count += shape.mesh.indices.size();
  }
  // tinyobjloader drops a face with fewer than three corners (with a warning that names
  // no line): find the first such `f` line ourselves.
  if (face_count != positions.face_lines.size()) {
    for (std::size_t i = 0; i < positions.face_lines.size(); ++i) {
      const std::size_t n = corners_on_line(text, positions.face_starts[i]);
      if (n < 3) {
        malformed(function, path, positions.face_lines[i],
                  "face with " + std::to_string(n) + " corners");
      }
    }
    malformed(function, path, 0,
              "tinyobjloader read " + std::to_string(face_count) + " faces of " +
                  std::to_string(positions.face_lines.size()) + " `f` lines: " + warning);
  }

  std::vector<int> uv_indices;
  std::vector<int> normal_indices;
  mesh.corners.reserve(corner_count);
  mesh.offsets.reserve(face_count + 1);
  std::size_t f = 0;
  for (const auto& shape : shapes) {
    // tinyobjloader counts corners in an unsigned char: a longer face wraps around and
    // the counts no longer add up to the indices.
    std::size_t counted = 0;
    for (const unsigned char n : shape.mesh.num_face_vertices) counted += n;
    if (counted != shape.mesh.indices.size()) {
      malformed(function, path, 0, "a face with more than 255 corners (not supported)");
    }
    std::size_t next = 0;
    for (const unsigned char n : shape.mesh.num_face_vertices) {
      for (std::size_t c = next; c < next + n; ++c) {
        // tinyobjloader only warns about an out-of-range index (and resolves a negative
        // one past the start to a negative number): guard here.
        const int v = shape.mesh.indices[c].vertex_index;
        if (v < 0 || v >= vertex_count) {
          malformed(function, path, positions.face_lines[f],
                    "face index " + std::to_string(static_cast<long long>(v) + 1) +
                        " (negative indices resolved) out of range 1.." +
                        std::to_string(vertex_count));
        }
        mesh.corners.push_back(v);
        if (attributes != nullptr) {
          uv_indices.push_back(shape.mesh.indices[c].texcoord_index);
          normal_indices.push_back(shape.mesh.indices[c].normal_index);
        }
      }
      mesh.offsets.push_back(static_cast<int>(mesh.corners.size()));
      next += n;
      ++f;
    }
  }
  if (attributes != nullptr) {
    attributes->corner_uvs = corner_uvs(attrib, uv_indices);
    attributes->normals = vertex_normals(attrib, mesh.corners, normal_indices, mesh.vertex_count());
    face_parts(positions, *attributes);
  }
  return mesh;
}

Vertices read_obj_vertices(const std::filesystem::path& path) {
  constexpr const char* function = "read_obj_vertices";
  return to_vertices(scan(file_text(path, function), path, function, false).xyz);
}

void write_obj(const std::filesystem::path& path, const PolygonMesh& mesh) {
  std::string out;
  out.reserve(mesh.vertex_count() * 60 + mesh.corners.size() * 8 + 64);
  out += "# facerelay write_obj\n";
  char buffer[64];
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) {
    out += 'v';
    for (int k = 0; k < 3; ++k) {
      buffer[0] = ' ';
      // Shortest representation that reads back to the same double.
      const auto result = std::to_chars(buffer + 1, buffer + sizeof buffer, mesh.V(i, k));
      out.append(buffer, result.ptr);
    }
    out += '\n';
  }
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    out += 'f';
    for (const int v : mesh.face(f)) {
      buffer[0] = ' ';
      const auto result = std::to_chars(buffer + 1, buffer + sizeof buffer, v + 1);
      out.append(buffer, result.ptr);
    }
    out += '\n';
  }
  std::ofstream file(path, std::ios::binary);
  if (!file) throw IoError("write_obj: cannot open '" + path.string() + "' for writing");
  file.write(out.data(), static_cast<std::streamsize>(out.size()));
  file.close();
  if (!file) throw IoError("write_obj: cannot write '" + path.string() + "'");
}

namespace {

void append_number(std::string& out, double x) {
  char buffer[64];
  buffer[0] = ' ';
  const auto result = std::to_chars(buffer + 1, buffer + sizeof buffer, x);
  out.append(buffer, result.ptr);
}

void write_text_file(const std::filesystem::path& path, const std::string& out) {
  std::ofstream file(path, std::ios::binary);
  if (!file) throw IoError("write_obj: cannot open '" + path.string() + "' for writing");
  file.write(out.data(), static_cast<std::streamsize>(out.size()));
  file.close();
  if (!file) throw IoError("write_obj: cannot write '" + path.string() + "'");
}

}  // namespace

void write_obj(const std::filesystem::path& path, const Vertices& V, const DrawableMesh& mesh) {
  if (static_cast<std::size_t>(V.rows()) != mesh.vertex_count) {
    throw InvalidInputError("write_obj: " + std::to_string(V.rows()) +
                            " positions for a drawable mesh of " +
                            std::to_string(mesh.vertex_count) + " vertices");
  }
  const bool has_uvs = !mesh.corner_uvs.empty();
  const bool has_normals = !mesh.normals.empty();
  std::string out;
  out.reserve(static_cast<std::size_t>(V.rows()) * 60 + mesh.triangles.size() * 30 + 64);
  out += "# facerelay write_obj (drawable mesh)\n";
  for (Eigen::Index i = 0; i < V.rows(); ++i) {
    out += 'v';
    for (int k = 0; k < 3; ++k) append_number(out, V(i, k));
    out += '\n';
  }
  for (std::size_t i = 0; has_uvs && i + 1 < mesh.corner_uvs.size(); i += 2) {
    out += "vt";
    append_number(out, mesh.corner_uvs[i]);
    append_number(out, mesh.corner_uvs[i + 1]);
    out += '\n';
  }
  for (std::size_t i = 0; has_normals && i + 2 < mesh.normals.size(); i += 3) {
    out += "vn";
    for (std::size_t k = 0; k < 3; ++k) append_number(out, mesh.normals[i + k]);
    out += '\n';
  }
  for (const DrawablePart& part : mesh.parts) {
    if (!part.name.empty()) out += "usemtl " + part.name + "\n";
    for (std::size_t t = part.first_triangle; t < part.first_triangle + part.triangle_count; ++t) {
      out += 'f';
      for (std::size_t c = 3 * t; c < 3 * t + 3; ++c) {
        const std::string v = std::to_string(mesh.triangles[c] + 1);
        out += ' ' + v;
        if (has_uvs || has_normals) out += '/';
        if (has_uvs) out += std::to_string(c + 1);
        if (has_normals) out += '/' + v;
      }
      out += '\n';
    }
  }
  write_text_file(path, out);
}

}  // namespace facerelay
