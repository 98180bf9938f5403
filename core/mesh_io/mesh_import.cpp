#include "core/mesh_io/mesh_import.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <unordered_map>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include <assimp/material.h>
#include <assimp/metadata.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

#include "core/errors.h"
#include "core/obj.h"
#include "core/mesh_io/glb.h"

namespace facerelay::mesh_io {
namespace {

std::string lower_extension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

/// One mesh of the scene where a node places it.
struct Placed {
  const aiMesh* mesh = nullptr;
  aiMatrix4x4 transform;  ///< the node's, composed from the root
  std::size_t array = 0;  ///< its VertexArray
};

void place_meshes(const aiScene& scene, const aiNode& node, const aiMatrix4x4& parent,
                  std::vector<Placed>& out) {
  const aiMatrix4x4 transform = parent * node.mTransformation;
  for (unsigned i = 0; i < node.mNumMeshes; ++i) {
    if (node.mMeshes[i] < scene.mNumMeshes)
      out.push_back({scene.mMeshes[node.mMeshes[i]], transform, 0});
  }
  for (unsigned c = 0; c < node.mNumChildren; ++c) {
    if (node.mChildren[c] != nullptr) place_meshes(scene, *node.mChildren[c], transform, out);
  }
}

/// The part's name: the material's, unless it has none (or Assimp's default), then the
/// mesh's.
std::string part_name(const aiScene& scene, const aiMesh& mesh) {
  if (mesh.mMaterialIndex < scene.mNumMaterials) {
    aiString name;
    if (scene.mMaterials[mesh.mMaterialIndex]->Get(AI_MATKEY_NAME, name) == AI_SUCCESS &&
        name.length > 0 && std::string(name.C_Str()) != AI_DEFAULT_MATERIAL_NAME) {
      return name.C_Str();
    }
  }
  return mesh.mName.C_Str();
}

/// The file's unit where the format states one: glTF's metres; an FBX's UnitScaleFactor
/// (centimetres per unit) as mm, cm or m, else as a factor to centimetres.
struct FileUnits {
  std::optional<Units> units;
  double to_cm = 1.0;  ///< applied to positions when the unit is none of mm, cm, m
  std::string source;
};

FileUnits file_units(const aiScene& scene, const std::string& ext) {
  FileUnits u;
  if (ext == ".gltf" || ext == ".glb") {
    u.units = Units::Metres;
    u.source = "the file (glTF: metres, by its specification)";
    return u;
  }
  if (ext != ".fbx" || scene.mMetaData == nullptr) return u;
  double cm_per_unit = 0.0;
  float as_float = 0.0f;
  if (!scene.mMetaData->Get("UnitScaleFactor", cm_per_unit)) {
    if (!scene.mMetaData->Get("UnitScaleFactor", as_float)) return u;
    cm_per_unit = as_float;
  }
  if (!(cm_per_unit > 0.0) || !std::isfinite(cm_per_unit)) return u;
  const auto near = [&](double x) { return std::abs(cm_per_unit - x) <= 1e-6 * x; };
  const std::string factor =
      "the file (FBX UnitScaleFactor " + std::to_string(cm_per_unit) + " cm per unit";
  if (near(0.1)) {
    u.units = Units::Millimetres;
  } else if (near(1.0)) {
    u.units = Units::Centimetres;
  } else if (near(100.0)) {
    u.units = Units::Metres;
  } else {
    u.units = Units::Centimetres;
    u.to_cm = cm_per_unit;
    u.source = factor + ", converted to cm)";
    return u;
  }
  u.source = factor + ")";
  return u;
}

/// A position's key for welding: the coordinates' bits, with −0 as +0.
using PositionKey = std::array<std::uint64_t, 3>;

struct PositionKeyHash {
  std::size_t operator()(const PositionKey& k) const {
    return std::hash<std::uint64_t>()(k[0] * 0x9E3779B97F4A7C15ull ^ k[1] * 0xC2B2AE3D27D4EB4Full ^
                                      k[2]);
  }
};

PositionKey position_key(const Eigen::Vector3d& p) {
  PositionKey k{};
  for (int a = 0; a < 3; ++a) {
    const double x = p[a] + 0.0;
    std::memcpy(&k[static_cast<std::size_t>(a)], &x, sizeof x);
  }
  return k;
}

/// One vertex array of the scene: glTF primitives that share their accessors come out of
/// Assimp as meshes with equal copies of the whole array; they are one array here.
struct VertexArray {
  const aiMesh* mesh = nullptr;  ///< the first mesh that has it
  aiMatrix4x4 transform;
  std::vector<bool> is_used;   ///< a face of one of its meshes uses the vertex
  std::vector<int> vertex_of;  ///< the output vertex of each of its vertices, or −1
};

bool is_same_array(const VertexArray& a, const Placed& p) {
  const aiMesh& m = *a.mesh;
  const aiMesh& n = *p.mesh;
  if (m.mNumVertices != n.mNumVertices || !(a.transform == p.transform)) return false;
  if (&m == &n) return true;
  if (std::memcmp(m.mVertices, n.mVertices, sizeof(aiVector3D) * m.mNumVertices) != 0) return false;
  if (m.HasTextureCoords(0) != n.HasTextureCoords(0)) return false;
  return !m.HasTextureCoords(0) || std::memcmp(m.mTextureCoords[0], n.mTextureCoords[0],
                                               sizeof(aiVector3D) * m.mNumVertices) == 0;
}

/// The vertex arrays of the placed meshes (each Placed::array set), with the vertices
/// their faces use. \throw InvalidInputError for a face index out of range.
[[noreturn]] void unusable(const std::filesystem::path& path, const std::string& why) {
  throw InvalidInputError("read_mesh: '" + path.string() + "': " + why);
}

/// The vertex arrays of the placed meshes (each Placed::array set), with the vertices
/// their faces use.
std::vector<VertexArray> vertex_arrays(std::vector<Placed>& placed,
                                       const std::filesystem::path& path) {
  std::vector<VertexArray> arrays;
  for (Placed& p : placed) {
    std::size_t a = 0;
    while (a < arrays.size() && !is_same_array(arrays[a], p)) ++a;
    if (a == arrays.size()) {
      arrays.push_back({p.mesh, p.transform, std::vector<bool>(p.mesh->mNumVertices, false), {}});
    }
    p.array = a;
    for (unsigned f = 0; f < p.mesh->mNumFaces; ++f) {
      const aiFace& af = p.mesh->mFaces[f];
      if (af.mNumIndices < 3) continue;
      for (unsigned c = 0; c < af.mNumIndices; ++c) {
        if (af.mIndices[c] >= p.mesh->mNumVertices) {
          unusable(path, std::string("mesh '") + p.mesh->mName.C_Str() +
                             "' has a face index out of range");
        }
        arrays[a].is_used[af.mIndices[c]] = true;
      }
    }
  }
  return arrays;
}

/// The `_STREAM_VERTEX` values of a GLB written by rig_glb (rig_gltf.h), when every
/// primitive names the same such accessor and its values are stream indices (integers
/// below the count, each naming a vertex that names itself); empty otherwise (another
/// writer's file, a .gltf).
std::vector<std::uint32_t> stream_vertices(const std::filesystem::path& path) {
  if (lower_extension(path) != ".glb") return {};
  try {
    const GlbChunks chunks = parse_glb(read_file_bytes(path));
    const nlohmann::json doc = nlohmann::json::parse(chunks.json);
    std::optional<int> accessor;
    for (const nlohmann::json& m : doc.at("meshes")) {
      for (const nlohmann::json& primitive : m.at("primitives")) {
        const nlohmann::json& attributes = primitive.at("attributes");
        if (!attributes.contains("_STREAM_VERTEX")) return {};
        const int a = attributes["_STREAM_VERTEX"].get<int>();
        if (accessor && *accessor != a) return {};
        accessor = a;
      }
    }
    if (!accessor) return {};
    const nlohmann::json& a = doc.at("accessors").at(static_cast<std::size_t>(*accessor));
    if (a.at("componentType") != 5126 || a.at("type") != "SCALAR") return {};
    const nlohmann::json& view = doc.at("bufferViews").at(a.at("bufferView").get<std::size_t>());
    if (view.value("byteStride", 4) != 4) return {};
    const std::size_t count = a.at("count").get<std::size_t>();
    const std::size_t offset =
        view.value("byteOffset", std::size_t{0}) + a.value("byteOffset", std::size_t{0});
    if (offset > chunks.bin.size() || count > (chunks.bin.size() - offset) / 4) return {};
    std::vector<std::uint32_t> stream(count);
    for (std::size_t g = 0; g < count; ++g) {
      float x = 0.0f;
      std::memcpy(&x, chunks.bin.data() + offset + 4 * g, 4);
      if (!(x >= 0.0f) || x >= static_cast<float>(count) || x != std::floor(x)) return {};
      stream[g] = static_cast<std::uint32_t>(x);
    }
    for (std::size_t g = 0; g < count; ++g) {
      if (stream[stream[g]] != stream[g]) return {};
    }
    return stream;
  } catch (const std::exception&) {
    return {};
  }
}

MeshRead read_with_assimp(const std::filesystem::path& path, const MeshReadOptions& options) {
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw IoError("read_mesh: cannot open '" + path.string() + "'");
  }
  Assimp::Importer importer;
  // No post-processing: no triangulation (quads and n-gons stay), no joining (welding is
  // ours, by position only), no generated normals.
  const aiScene* scene = importer.ReadFile(path.string(), 0);
  if (scene == nullptr) unusable(path, std::string("Assimp: ") + importer.GetErrorString());
  if (scene->mRootNode == nullptr || scene->mNumMeshes == 0) {
    unusable(path, "the scene holds no mesh (Assimp read it: " + std::to_string(scene->mNumMeshes) +
                       " meshes)");
  }
  MeshRead r;
  r.reader = "Assimp (" + lower_extension(path) + ")";
  const FileUnits units = file_units(*scene, lower_extension(path));
  if (options.units) {
    r.units = *options.units;
    r.units_source = "--mesh-units";
  } else if (units.units) {
    r.units = *units.units;
    r.units_source = units.source;
    r.is_unit_stated = true;
  } else {
    r.units = Units::Centimetres;
    r.units_source = "the default, the ICT kit's; the format states none";
  }
  const double scale = options.units ? 1.0 : units.to_cm;

  std::vector<Placed> placed;
  place_meshes(*scene, *scene->mRootNode, aiMatrix4x4(), placed);
  if (placed.empty()) unusable(path, "no node of the scene places a mesh");
  r.file_meshes = placed.size();

  bool has_uvs = true;
  bool has_normals = true;
  for (const Placed& p : placed) {
    has_uvs = has_uvs && p.mesh->HasTextureCoords(0);
    has_normals = has_normals && p.mesh->HasNormals();
  }
  std::vector<VertexArray> arrays = vertex_arrays(placed, path);
  const std::vector<std::uint32_t> stream = stream_vertices(path);

  // Vertices: each array's in its order, those its meshes' faces use; through the stream
  // map for a GLB of rig_glb, else welded at equal positions.
  std::vector<double> xyz;
  std::vector<double> normal_sums;
  std::unordered_map<PositionKey, int, PositionKeyHash> at_position;
  for (VertexArray& array : arrays) {
    const aiMesh& m = *array.mesh;
    r.file_vertices += m.mNumVertices;
    aiMatrix3x3 normal_matrix(array.transform);
    normal_matrix.Inverse().Transpose();
    const bool is_streamed = stream.size() == m.mNumVertices;
    if (is_streamed) r.reader += ", vertices through _STREAM_VERTEX";
    array.vertex_of.assign(m.mNumVertices, -1);
    for (unsigned v = 0; v < m.mNumVertices; ++v) {
      const bool is_kept = is_streamed ? stream[v] == v : array.is_used[v];
      if (!is_kept) continue;
      const aiVector3D q = array.transform * m.mVertices[v];
      const Eigen::Vector3d position = scale * Eigen::Vector3d(q.x, q.y, q.z);
      int index = static_cast<int>(xyz.size() / 3);
      if (!is_streamed && options.weld == MeshWeld::Position) {
        const auto [it, is_first] = at_position.emplace(position_key(position), index);
        if (!is_first) {
          index = it->second;
          ++r.welded;
        }
      }
      if (index == static_cast<int>(xyz.size() / 3)) {
        xyz.insert(xyz.end(), {position.x(), position.y(), position.z()});
        normal_sums.insert(normal_sums.end(), {0.0, 0.0, 0.0});
      }
      array.vertex_of[v] = index;
    }
    if (is_streamed) {
      for (unsigned v = 0; v < m.mNumVertices; ++v) {
        array.vertex_of[v] = array.vertex_of[stream[v]];
        if (stream[v] != v) ++r.welded;
      }
    }
    for (unsigned v = 0; has_normals && v < m.mNumVertices; ++v) {
      if (array.vertex_of[v] < 0) continue;
      const aiVector3D n = normal_matrix * m.mNormals[v];
      const double length = std::sqrt(double(n.x) * n.x + double(n.y) * n.y + double(n.z) * n.z);
      if (!(length > 0.0)) continue;
      const auto at = 3 * static_cast<std::size_t>(array.vertex_of[v]);
      normal_sums[at] += n.x / length;
      normal_sums[at + 1] += n.y / length;
      normal_sums[at + 2] += n.z / length;
    }
  }

  // Faces: the meshes in scene order, each one part.
  std::map<std::string, std::uint32_t> part_index;
  PolygonMesh& mesh = r.mesh;
  MeshAttributes& attributes = r.attributes;
  std::vector<int> face;
  for (std::size_t i = 0; i < placed.size(); ++i) {
    const aiMesh& m = *placed[i].mesh;
    const VertexArray& array = arrays[placed[i].array];
    const std::string name = part_name(*scene, m);
    const auto [part, is_new] =
        part_index.emplace(name, static_cast<std::uint32_t>(attributes.part_names.size()));
    if (is_new) attributes.part_names.push_back(name);
    for (unsigned f = 0; f < m.mNumFaces; ++f) {
      const aiFace& af = m.mFaces[f];
      if (af.mNumIndices < 3) {
        ++r.skipped_faces;
        continue;
      }
      face.clear();
      for (unsigned c = 0; c < af.mNumIndices; ++c) {
        face.push_back(array.vertex_of[af.mIndices[c]]);
        if (has_uvs) {
          const aiVector3D& uv = m.mTextureCoords[0][af.mIndices[c]];
          attributes.corner_uvs.push_back(uv.x);
          attributes.corner_uvs.push_back(uv.y);
        }
      }
      mesh.add_face(face);
      attributes.face_parts.push_back(part->second);
    }
  }
  if (mesh.face_count() == 0) {
    unusable(path, "no faces: " + std::to_string(placed.size()) + " meshes, " +
                       std::to_string(r.file_vertices) + " vertices, " +
                       std::to_string(r.skipped_faces) + " points and lines");
  }
  mesh.V = Eigen::Map<const Vertices>(xyz.data(), static_cast<Eigen::Index>(xyz.size() / 3), 3);
  if (has_normals) {
    attributes.normals.assign(normal_sums.size(), 0.0f);
    for (std::size_t v = 0; v < normal_sums.size() / 3; ++v) {
      const double length = std::sqrt(normal_sums[3 * v] * normal_sums[3 * v] +
                                      normal_sums[3 * v + 1] * normal_sums[3 * v + 1] +
                                      normal_sums[3 * v + 2] * normal_sums[3 * v + 2]);
      if (!(length > 0.0)) continue;
      for (std::size_t k = 0; k < 3; ++k)
        attributes.normals[3 * v + k] = static_cast<float>(normal_sums[3 * v + k] / length);
    }
  }
  return r;
}

}  // namespace

MeshRead read_mesh(const std::filesystem::path& path, const MeshReadOptions& options) {
  if (lower_extension(path) == ".obj" && !options.is_assimp_forced) {
    MeshRead r;
    r.mesh = read_obj(path, &r.attributes);
    r.reader = "core OBJ reader";
    r.units = options.units.value_or(Units::Centimetres);
    r.units_source = options.units ? "--mesh-units" : "the default, the ICT kit's";
    r.file_meshes = 1;
    r.file_vertices = r.mesh.vertex_count();
    return r;
  }
  return read_with_assimp(path, options);
}

std::optional<MeshWeld> parse_mesh_weld(const std::string& text) {
  if (text == "position") return MeshWeld::Position;
  if (text == "none") return MeshWeld::None;
  return std::nullopt;
}

}  // namespace facerelay::mesh_io
