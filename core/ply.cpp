#include "core/ply.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "core/errors.h"

namespace facerelay {
namespace {

// ---------------------------------------------------------------------------------------
// Writing

void put_u32(std::string& out, std::uint32_t value) {
  // Little-endian whatever the host is.
  for (int i = 0; i < 4; ++i) out += static_cast<char>((value >> (8 * i)) & 0xffu);
}

void put_float(std::string& out, float value) {
  std::uint32_t bits = 0;
  std::memcpy(&bits, &value, sizeof bits);
  put_u32(out, bits);
}

// ---------------------------------------------------------------------------------------
// Reading

enum class Scalar { int8, uint8, int16, uint16, int32, uint32, float32, float64 };

Scalar scalar_type(const std::string& name, const std::string& where) {
  if (name == "char" || name == "int8") return Scalar::int8;
  if (name == "uchar" || name == "uint8") return Scalar::uint8;
  if (name == "short" || name == "int16") return Scalar::int16;
  if (name == "ushort" || name == "uint16") return Scalar::uint16;
  if (name == "int" || name == "int32") return Scalar::int32;
  if (name == "uint" || name == "uint32") return Scalar::uint32;
  if (name == "float" || name == "float32") return Scalar::float32;
  if (name == "double" || name == "float64") return Scalar::float64;
  throw InvalidInputError(where + ": unknown property type '" + name + "'");
}

std::size_t scalar_size(Scalar type) {
  switch (type) {
    case Scalar::int8:
    case Scalar::uint8:
      return 1;
    case Scalar::int16:
    case Scalar::uint16:
      return 2;
    case Scalar::int32:
    case Scalar::uint32:
    case Scalar::float32:
      return 4;
    case Scalar::float64:
      return 8;
  }
  return 0;
}

struct Property {
  std::string name;
  Scalar type = Scalar::float32;  ///< the value type (list items for a list)
  bool is_list = false;
  Scalar count_type = Scalar::uint8;
};

struct Element {
  std::string name;
  std::size_t count = 0;
  std::vector<Property> properties;
};

/// Reads values one at a time from either encoding.
class ValueSource {
 public:
  ValueSource(const std::string& data, std::size_t begin, bool is_binary, std::string where)
      : data_(data), at_(begin), is_binary_(is_binary), where_(std::move(where)) {
    if (!is_binary_) text_.str(data_.substr(begin));
  }

  double next(Scalar type) {
    if (!is_binary_) {
      double value = 0.0;
      if (!(text_ >> value))
        throw InvalidInputError(where_ + ": truncated or malformed ASCII data");
      return value;
    }
    const std::size_t size = scalar_size(type);
    if (at_ + size > data_.size()) throw InvalidInputError(where_ + ": truncated binary data");
    std::uint64_t bits = 0;
    for (std::size_t i = 0; i < size; ++i) {
      bits |= static_cast<std::uint64_t>(static_cast<unsigned char>(data_[at_ + i])) << (8 * i);
    }
    at_ += size;
    switch (type) {
      case Scalar::int8:
        return static_cast<std::int8_t>(bits);
      case Scalar::uint8:
        return static_cast<std::uint8_t>(bits);
      case Scalar::int16:
        return static_cast<std::int16_t>(bits);
      case Scalar::uint16:
        return static_cast<std::uint16_t>(bits);
      case Scalar::int32:
        return static_cast<std::int32_t>(bits);
      case Scalar::uint32:
        return static_cast<std::uint32_t>(bits);
      case Scalar::float32: {
        const auto word = static_cast<std::uint32_t>(bits);
        float value = 0.0f;
        std::memcpy(&value, &word, sizeof value);
        return value;
      }
      case Scalar::float64: {
        double value = 0.0;
        std::memcpy(&value, &bits, sizeof value);
        return value;
      }
    }
    return 0.0;
  }

 private:
  const std::string& data_;
  std::size_t at_;
  bool is_binary_;
  std::string where_;
  std::istringstream text_;
};

int find_property(const Element& element, std::initializer_list<const char*> names) {
  for (std::size_t i = 0; i < element.properties.size(); ++i) {
    for (const char* name : names) {
      if (element.properties[i].name == name) return static_cast<int>(i);
    }
  }
  return -1;
}

struct Anchor {
  double t;
  std::array<double, 3> rgb;
};

// Viridis (matplotlib, van der Walt and Smith) sampled at five points; sRGB luminance
// rises monotonically from the dark violet to the yellow.
constexpr std::array<Anchor, 5> viridis = {{
    {0.00, {68.0, 1.0, 84.0}},
    {0.25, {59.0, 82.0, 139.0}},
    {0.50, {33.0, 145.0, 140.0}},
    {0.75, {94.0, 201.0, 98.0}},
    {1.00, {253.0, 231.0, 37.0}},
}};

}  // namespace

void write_ply(const std::filesystem::path& path, const PolygonMesh& mesh,
               const VertexColours& colours) {
  const bool has_colours = colours.rows() > 0;
  if (has_colours && static_cast<std::size_t>(colours.rows()) != mesh.vertex_count()) {
    throw InvalidInputError("write_ply: '" + path.string() +
                            "': " + std::to_string(colours.rows()) + " colour rows for " +
                            std::to_string(mesh.vertex_count()) + " vertices");
  }
  std::string out = "ply\nformat binary_little_endian 1.0\ncomment facerelay write_ply\n";
  out += "element vertex " + std::to_string(mesh.vertex_count()) + "\n";
  out += "property float x\nproperty float y\nproperty float z\n";
  if (has_colours) out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out += "element face " + std::to_string(mesh.face_count()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  out.reserve(out.size() + mesh.vertex_count() * 15 + mesh.face_count() + mesh.corners.size() * 4);

  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) {
    for (int k = 0; k < 3; ++k) put_float(out, static_cast<float>(mesh.V(i, k)));
    if (has_colours) {
      for (int k = 0; k < 3; ++k) out += static_cast<char>(colours(i, k));
    }
  }
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    const auto face = mesh.face(f);
    if (face.size() > 255) {
      throw InvalidInputError("write_ply: '" + path.string() + "': face " + std::to_string(f) +
                              " has " + std::to_string(face.size()) +
                              " corners, a uchar count holds at most 255");
    }
    out += static_cast<char>(face.size());
    for (const int v : face) put_u32(out, static_cast<std::uint32_t>(v));
  }

  std::ofstream file(path, std::ios::binary);
  if (!file) throw IoError("write_ply: cannot open '" + path.string() + "' for writing");
  file.write(out.data(), static_cast<std::streamsize>(out.size()));
  file.close();
  if (!file) throw IoError("write_ply: cannot write '" + path.string() + "'");
}

PolygonMesh read_ply(const std::filesystem::path& path, VertexColours* colours,
                     MeshAttributes* attributes) {
  const std::string where = "read_ply: '" + path.string() + "'";
  std::ifstream file(path, std::ios::binary);
  if (!file) throw IoError("read_ply: cannot open '" + path.string() + "'");
  const std::string data{std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>()};

  // Header: lines up to "end_header".
  std::size_t at = 0;
  auto next_line = [&]() -> std::string {
    const std::size_t stop = data.find('\n', at);
    if (stop == std::string::npos) throw InvalidInputError(where + ": header without end_header");
    std::string line = data.substr(at, stop - at);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    at = stop + 1;
    return line;
  };
  if (next_line() != "ply") throw InvalidInputError(where + ": does not start with 'ply'");
  bool is_binary = false;
  bool has_format = false;
  std::vector<Element> elements;
  for (std::string line = next_line(); line != "end_header"; line = next_line()) {
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "comment" || keyword == "obj_info" || keyword.empty()) continue;
    if (keyword == "format") {
      std::string format;
      words >> format;
      if (format == "ascii") {
        is_binary = false;
      } else if (format == "binary_little_endian") {
        is_binary = true;
      } else {
        throw InvalidInputError(where + ": unsupported format '" + format + "'");
      }
      has_format = true;
    } else if (keyword == "element") {
      Element element;
      long long count = -1;
      if (!(words >> element.name >> count) || count < 0) {
        throw InvalidInputError(where + ": malformed element line '" + line + "'");
      }
      element.count = static_cast<std::size_t>(count);
      elements.push_back(element);
    } else if (keyword == "property") {
      if (elements.empty()) throw InvalidInputError(where + ": property before any element");
      Property property;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string count_type;
        std::string item_type;
        words >> count_type >> item_type;
        property.is_list = true;
        property.count_type = scalar_type(count_type, where);
        property.type = scalar_type(item_type, where);
      } else {
        property.type = scalar_type(type, where);
      }
      if (!(words >> property.name)) {
        throw InvalidInputError(where + ": malformed property line '" + line + "'");
      }
      elements.back().properties.push_back(property);
    } else {
      throw InvalidInputError(where + ": unknown header line '" + line + "'");
    }
  }
  if (!has_format) throw InvalidInputError(where + ": no format line");

  PolygonMesh mesh;
  VertexColours rgb;
  std::vector<float> normals;     // 3 per vertex, when the vertices have nx ny nz
  std::vector<float> vertex_uvs;  // 2 per vertex, when they have s t (u v, texture_u …)
  std::vector<float> face_uvs;    // 2 per corner, from a face list "texcoord"
  bool has_face_uvs = false;
  ValueSource source(data, at, is_binary, where);
  bool has_vertices = false;
  for (const Element& element : elements) {
    const bool is_vertex = element.name == "vertex";
    const bool is_face = element.name == "face";
    std::array<int, 3> xyz{-1, -1, -1};
    std::array<int, 3> colour{-1, -1, -1};
    std::array<int, 3> normal{-1, -1, -1};
    std::array<int, 2> uv{-1, -1};
    int indices = -1;
    int texcoords = -1;
    if (is_vertex) {
      has_vertices = true;
      xyz = {find_property(element, {"x"}), find_property(element, {"y"}),
             find_property(element, {"z"})};
      if (*std::min_element(xyz.begin(), xyz.end()) < 0) {
        throw InvalidInputError(where + ": vertex element lacks x, y or z");
      }
      colour = {find_property(element, {"red", "r"}), find_property(element, {"green", "g"}),
                find_property(element, {"blue", "b"})};
      mesh.V.resize(static_cast<Eigen::Index>(element.count), 3);
      if (colour[0] >= 0 && colour[1] >= 0 && colour[2] >= 0) {
        rgb.resize(static_cast<Eigen::Index>(element.count), 3);
      }
      normal = {find_property(element, {"nx"}), find_property(element, {"ny"}),
                find_property(element, {"nz"})};
      if (*std::min_element(normal.begin(), normal.end()) >= 0) normals.resize(3 * element.count);
      uv = {find_property(element, {"s", "u", "texture_u", "texture_s"}),
            find_property(element, {"t", "v", "texture_v", "texture_t"})};
      if (uv[0] >= 0 && uv[1] >= 0) vertex_uvs.resize(2 * element.count);
    }
    if (is_face) {
      indices = find_property(element, {"vertex_indices", "vertex_index"});
      if (indices < 0 || !element.properties[static_cast<std::size_t>(indices)].is_list) {
        throw InvalidInputError(where + ": face element lacks a vertex_indices list");
      }
      texcoords = find_property(element, {"texcoord"});
      if (texcoords >= 0 && !element.properties[static_cast<std::size_t>(texcoords)].is_list) {
        texcoords = -1;
      }
      has_face_uvs = texcoords >= 0;
    }
    std::vector<int> face;
    std::vector<float> list_values;
    for (std::size_t item = 0; item < element.count; ++item) {
      for (std::size_t p = 0; p < element.properties.size(); ++p) {
        const Property& property = element.properties[p];
        const int index = static_cast<int>(p);
        if (property.is_list) {
          const double n = source.next(property.count_type);
          if (n < 0 || n != std::floor(n)) {
            throw InvalidInputError(where + ": bad list length in element '" + element.name + "'");
          }
          face.clear();
          list_values.clear();
          for (int k = 0; k < static_cast<int>(n); ++k) {
            const double v = source.next(property.type);
            list_values.push_back(static_cast<float>(v));
            // An index that does not fit an int is out of range anyway (checked below).
            face.push_back(v >= 0.0 && v < 2147483647.0 ? static_cast<int>(v) : -1);
          }
          if (is_face && index == indices) {
            if (face.size() < 3) {
              throw InvalidInputError(where + ": face " + std::to_string(item) + " has " +
                                      std::to_string(face.size()) + " corners");
            }
            mesh.add_face(face);
          }
          if (is_face && index == texcoords) {
            // (u, v) per corner, in the corners' order.
            face_uvs.insert(face_uvs.end(), list_values.begin(), list_values.end());
          }
          continue;
        }
        const double value = source.next(property.type);
        if (!is_vertex) continue;
        const auto row = static_cast<Eigen::Index>(item);
        for (std::size_t k = 0; k < 3; ++k) {
          if (!normals.empty() && index == normal[k])
            normals[3 * item + k] = static_cast<float>(value);
          if (k < 2 && !vertex_uvs.empty() && index == uv[k]) {
            vertex_uvs[2 * item + k] = static_cast<float>(value);
          }
        }
        for (int k = 0; k < 3; ++k) {
          if (index == xyz[static_cast<std::size_t>(k)]) mesh.V(row, k) = value;
          if (rgb.rows() > 0 && index == colour[static_cast<std::size_t>(k)]) {
            rgb(row, k) = static_cast<std::uint8_t>(std::clamp(value, 0.0, 255.0));
          }
        }
      }
    }
  }
  if (!has_vertices) throw InvalidInputError(where + ": no vertex element");
  const auto vertex_count = static_cast<int>(mesh.vertex_count());
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    for (const int v : mesh.face(f)) {
      if (v < 0 || v >= vertex_count) {
        throw InvalidInputError(where + ": face " + std::to_string(f) + " index " +
                                std::to_string(v) + " out of range 0.." +
                                std::to_string(vertex_count - 1));
      }
    }
  }
  if (colours != nullptr) *colours = rgb;
  if (attributes != nullptr) {
    *attributes = MeshAttributes();
    if (has_face_uvs && face_uvs.size() == 2 * mesh.corners.size()) {
      attributes->corner_uvs = std::move(face_uvs);
    } else if (!vertex_uvs.empty()) {
      for (const int v : mesh.corners) {
        attributes->corner_uvs.push_back(vertex_uvs[2 * static_cast<std::size_t>(v)]);
        attributes->corner_uvs.push_back(vertex_uvs[2 * static_cast<std::size_t>(v) + 1]);
      }
    }
    for (std::size_t v = 0; v + 2 < normals.size(); v += 3) {
      const double length =
          std::sqrt(double(normals[v]) * normals[v] + double(normals[v + 1]) * normals[v + 1] +
                    double(normals[v + 2]) * normals[v + 2]);
      for (std::size_t k = 0; k < 3; ++k) {
        normals[v + k] = length > 0.0 && std::isfinite(length)
                             ? static_cast<float>(normals[v + k] / length)
                             : 0.0f;
      }
    }
    attributes->normals = std::move(normals);
  }
  return mesh;
}

Eigen::Matrix<std::uint8_t, 1, 3> colour_ramp(double value, double lo, double hi) {
  // NaN and an empty range go to the low end.
  double t = 0.0;
  if (hi > lo && !std::isnan(value)) t = std::clamp((value - lo) / (hi - lo), 0.0, 1.0);
  std::size_t segment = 0;
  while (segment + 2 < viridis.size() && t > viridis[segment + 1].t) ++segment;
  const Anchor& a = viridis[segment];
  const Anchor& b = viridis[segment + 1];
  const double s = (t - a.t) / (b.t - a.t);
  Eigen::Matrix<std::uint8_t, 1, 3> rgb;
  for (std::size_t k = 0; k < 3; ++k) {
    rgb(0, static_cast<Eigen::Index>(k)) =
        static_cast<std::uint8_t>(std::lround(a.rgb[k] + s * (b.rgb[k] - a.rgb[k])));
  }
  return rgb;
}

}  // namespace facerelay
