// read_mesh: OBJ through core's reader, every other format through Assimp; GLBs written
// by rig_glb read back (the round trip OBJ -> glTF -> build), PLY and FBX files written in
// the test, units, parts, welding at UV seams, and the errors that name why.

#include "core/mesh_io/mesh_import.h"

#include <gtest/gtest.h>

#include <assimp/scene.h>
#include <assimp/Exporter.hpp>
#include <assimp/Importer.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <memory>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "core/errors.h"
#include "core/ply.h"
#include "core/rig_builder.h"
#include "core/weight_matrix.h"
#include "gltf_test_support.h"
#include "core/mesh_io/glb.h"
#include "core/mesh_io/rig_gltf.h"

namespace facerelay::mesh_io {
namespace {

namespace fs = std::filesystem;

const fs::path& scratch() { return test::scratch_dir("facerelay_mesh_import_test"); }

std::string read_error(const fs::path& path, const MeshReadOptions& options = {}) {
  try {
    read_mesh(path, options);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

/// A cube of 6 quads, each face its own UV island (the unit square): every vertex is on
/// three islands, so a glTF of it splits each vertex in three.
PolygonMesh uv_cube(MeshAttributes& attributes) {
  PolygonMesh cube;
  cube.V.resize(8, 3);
  for (int i = 0; i < 8; ++i) cube.V.row(i) << (i & 1), (i >> 1) & 1, (i >> 2) & 1;
  const int faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  attributes = {};
  attributes.part_names = {"Skin", "Eyes"};
  for (int f = 0; f < 6; ++f) {
    cube.add_face(std::vector<int>(faces[f], faces[f] + 4));
    for (const float uv : {0.f, 0.f, 1.f, 0.f, 1.f, 1.f, 0.f, 1.f})
      attributes.corner_uvs.push_back(uv);
    attributes.face_parts.push_back(f < 4 ? 0 : 1);
  }
  return cube;
}

TEST(MeshImport, ObjGoesThroughCoresReaderInTheFilesOrder) {
  const fs::path path = test::ict_kit() / "identities/target_a.obj";
  const MeshRead r = read_mesh(path);
  const PolygonMesh core = read_obj(path);
  EXPECT_EQ(r.reader, "core OBJ reader");
  EXPECT_EQ(r.mesh.V, core.V);
  EXPECT_EQ(r.mesh.corners, core.corners);
  EXPECT_EQ(r.mesh.offsets, core.offsets);
  EXPECT_EQ(r.units, Units::Centimetres);
  EXPECT_FALSE(r.is_unit_stated);
}

TEST(MeshImport, AssimpsObjReaderGivesOneVertexPerCornerSoCoresIsKept) {
  // Why OBJ does not go through Assimp: its OBJ importer makes one vertex per face corner
  // (105,536 for the kit's 26,719), in face order; welded back by position they are
  // fewer than the file's (its distinct vertices at equal positions join) and in another
  // order, so the stream's order would not be the file's.
  const fs::path path = test::ict_kit() / "generic_neutral_mesh.obj";
  MeshReadOptions options;
  options.is_assimp_forced = true;
  options.weld = MeshWeld::None;
  const MeshRead corners = read_mesh(path, options);
  const PolygonMesh core = read_obj(path);
  EXPECT_EQ(corners.mesh.vertex_count(), core.corners.size());
  options.weld = MeshWeld::Position;
  const MeshRead welded = read_mesh(path, options);
  EXPECT_LT(welded.mesh.vertex_count(), core.vertex_count());
  EXPECT_EQ(welded.mesh.face_count(), core.face_count());
  // Its meshes are the file's usemtl parts, in the file's order, with their names.
  MeshAttributes attributes;
  read_obj(path, &attributes);
  EXPECT_EQ(welded.attributes.part_names, attributes.part_names);
}

TEST(MeshImport, PlyOfTheIctHeadGivesItsVerticesAndFaces) {
  const PolygonMesh core = read_obj(test::ict_kit() / "identities/target_a.obj");
  const fs::path path = scratch() / "target_a.ply";
  write_ply(path, core);  // binary, float positions, the quads as quads
  MeshReadOptions options;
  options.weld = MeshWeld::None;
  const MeshRead r = read_mesh(path, options);
  EXPECT_EQ(r.units, Units::Centimetres);  // PLY states no unit
  ASSERT_EQ(r.mesh.vertex_count(), core.vertex_count());
  EXPECT_EQ(r.mesh.corners, core.corners);
  EXPECT_EQ(r.mesh.offsets, core.offsets) << "quads and n-gons are kept";
  for (Eigen::Index i = 0; i < core.V.rows(); ++i)
    for (int a = 0; a < 3; ++a)
      ASSERT_EQ(r.mesh.V(i, a), static_cast<double>(static_cast<float>(core.V(i, a))));
}

/// The ICT rig of target_a, exported as GLB once.
class GlbRoundTrip : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // glTF holds triangles only: the kit's quads come back as their triangulation, whose
    // rig is another (the method's smoothing and parameterization see the diagonals).
    // The round trip starts from the triangulated head, as an OBJ file.
    quads_ = std::make_unique<Rig>(test::ict_rig(false));
    const Rig& quads = *quads_;
    triangles_obj_ = scratch() / "target_a_triangles.obj";
    PolygonMesh triangulated;
    triangulated.V = read_obj(test::ict_kit() / "identities/target_a.obj").V;
    for (std::size_t t = 0; t < quads.mesh->triangle_count(); ++t) {
      const std::vector<int> face(
          quads.mesh->triangles.begin() + 3 * static_cast<std::ptrdiff_t>(t),
          quads.mesh->triangles.begin() + 3 * static_cast<std::ptrdiff_t>(t) + 3);
      triangulated.add_face(face);
    }
    write_obj(triangles_obj_, triangulated);
    rig_ = std::make_unique<Rig>(test::ict_rig_from(triangles_obj_));
    path_ = scratch() / "target_a.glb";
    write_file_bytes(path_, rig_glb(*rig_));
  }
  static void TearDownTestSuite() {
    rig_.reset();
    quads_.reset();
  }
  static inline std::unique_ptr<Rig> quads_;  ///< of the kit's OBJ, quads and all
  static inline std::unique_ptr<Rig> rig_;    ///< of its triangulation
  static inline fs::path triangles_obj_;
  static inline fs::path path_;
};

TEST_F(GlbRoundTrip, ReadsAsMetresVertexForVertex) {
  MeshReadOptions options;
  options.weld = MeshWeld::None;
  const MeshRead r = read_mesh(path_, options);
  EXPECT_EQ(r.units, Units::Metres);
  EXPECT_TRUE(r.is_unit_stated);
  ASSERT_EQ(r.mesh.vertex_count(), rig_->vertex_count);
  for (std::size_t i = 0; i < 3 * rig_->vertex_count; ++i) {
    const auto v = static_cast<Eigen::Index>(i / 3);
    ASSERT_EQ(r.mesh.V(v, static_cast<int>(i % 3)),
              static_cast<double>(static_cast<float>(0.01 * rig_->rest[i])));
  }
  // The drawable mesh's triangles, in order.
  ASSERT_EQ(r.mesh.corners.size(), rig_->mesh->triangles.size());
  for (std::size_t c = 0; c < r.mesh.corners.size(); ++c)
    ASSERT_EQ(static_cast<std::uint32_t>(r.mesh.corners[c]), rig_->mesh->triangles[c]);
}

TEST_F(GlbRoundTrip, MeshUnitsWinOverTheFiles) {
  MeshReadOptions options;
  options.weld = MeshWeld::None;
  options.units = Units::Centimetres;
  const MeshRead r = read_mesh(path_, options);
  EXPECT_EQ(r.units, Units::Centimetres);
  EXPECT_EQ(r.units_source, "--mesh-units");
  EXPECT_FALSE(r.is_unit_stated);
  EXPECT_EQ(r.mesh.V(0, 0), static_cast<double>(static_cast<float>(0.01 * rig_->rest[0])))
      << "named, not converted";
}

TEST_F(GlbRoundTrip, BuildsTheSameRigAsTheObj) {
  // OBJ -> rig -> GLB -> read_mesh -> rig: the GLB's metres back in the layout's cm
  // (as build does), the same weights up to the float rounding of the positions.
  MeshReadOptions options;
  options.weld = MeshWeld::None;
  MeshRead r = read_mesh(path_, options);
  r.mesh.V *= unit_scale(r.units, Units::Centimetres);
  const MarkerLayout layout = read_marker_layout(test::ict_kit() / "markers/ict39.json");
  const RigBuildOptions build_options = ict_rig_build_options();
  const BuildResult build = build_weights(r.mesh, layout, build_options);
  const Rig back =
      make_rig(r.mesh, layout, build, "target_a", rig_build_options_summary(build_options));
  ASSERT_EQ(back.vertex_count, rig_->vertex_count);
  EXPECT_EQ(back.marker_vertices, rig_->marker_vertices);
  EXPECT_EQ(back.key_triangles, rig_->key_triangles);
  for (std::size_t i = 0; i < back.rest.size(); ++i)
    ASSERT_NEAR(back.rest[i], rig_->rest[i], 1e-6 * (1.0 + std::abs(rig_->rest[i]))) << i;
  const Eigen::SparseMatrix<double, Eigen::RowMajor> a = to_sparse(rig_->W);
  const Eigen::SparseMatrix<double, Eigen::RowMajor> b = to_sparse(back.W);
  const Eigen::MatrixXd delta = (Eigen::MatrixXd(a) - Eigen::MatrixXd(b)).cwiseAbs();
  const double difference = delta.maxCoeff();
  std::cout << "triangulated head, OBJ against GLB: largest weight difference " << difference
            << "\n";
  EXPECT_LT(difference, 1e-4) << "largest weight difference";
  // For the record (no bound): the kit's quad OBJ's rig against the same GLB's.
  const Eigen::MatrixXd quad_delta =
      (Eigen::MatrixXd(to_sparse(quads_->W)) - Eigen::MatrixXd(b)).cwiseAbs();
  Eigen::Index rows = 0;
  for (Eigen::Index v = 0; v < quad_delta.rows(); ++v) rows += quad_delta.row(v).maxCoeff() > 1e-4;
  std::cout << "quad head OBJ against the GLB: " << rows << " of " << quad_delta.rows()
            << " rows differ by more than 1e-4, largest " << quad_delta.maxCoeff() << "\n";
  EXPECT_GT(a.nonZeros(), 0);
}

TEST(MeshImport, GlbOfTheDrawnIctRigGivesItsVerticesPartsAndUvsBack) {
  // The kit's 12 parts as 12 primitives on one vertex array with 1,997 seam copies: read
  // back through _STREAM_VERTEX, vertex for vertex (its distinct vertices at
  // equal positions stay distinct), parts in order with their names.
  const Rig rig = test::ict_rig(true);
  RigGltfSummary summary;
  const fs::path path = scratch() / "target_a_drawn.glb";
  write_file_bytes(path, rig_glb(rig, &summary));
  const MeshRead r = read_mesh(path);
  EXPECT_NE(r.reader.find("_STREAM_VERTEX"), std::string::npos) << r.reader;
  ASSERT_EQ(r.mesh.vertex_count(), rig.vertex_count);
  EXPECT_EQ(r.welded, summary.seam_copies);
  for (std::size_t i = 0; i < 3 * rig.vertex_count; ++i) {
    ASSERT_EQ(r.mesh.V(static_cast<Eigen::Index>(i / 3), static_cast<int>(i % 3)),
              static_cast<double>(static_cast<float>(0.01 * rig.rest[i])));
  }
  const DrawableMesh& drawn = *rig.mesh;
  ASSERT_EQ(r.mesh.corners.size(), drawn.triangles.size());
  ASSERT_EQ(r.attributes.corner_uvs.size(), drawn.corner_uvs.size());
  for (std::size_t c = 0; c < drawn.triangles.size(); ++c) {
    ASSERT_EQ(static_cast<std::uint32_t>(r.mesh.corners[c]), drawn.triangles[c]);
    ASSERT_FLOAT_EQ(r.attributes.corner_uvs[2 * c], drawn.corner_uvs[2 * c]);
    ASSERT_NEAR(r.attributes.corner_uvs[2 * c + 1], drawn.corner_uvs[2 * c + 1], 1.2e-7)
        << "v, through glTF's 1 - v";
  }
  ASSERT_EQ(r.attributes.part_names.size(), drawn.parts.size());
  for (std::size_t p = 0; p < drawn.parts.size(); ++p) {
    EXPECT_EQ(r.attributes.part_names[p], drawn.parts[p].name);
    for (std::size_t t = drawn.parts[p].first_triangle;
         t < drawn.parts[p].first_triangle + drawn.parts[p].triangle_count; ++t) {
      ASSERT_EQ(r.attributes.face_parts[t], p);
    }
  }
  EXPECT_EQ(drawable_mesh(r.mesh, r.attributes).parts, drawn.parts);
}

TEST(MeshImport, SeamCopiesWeldBackToTheStreamsVerticesWithTheirUvsPerCorner) {
  MeshAttributes attributes;
  const PolygonMesh cube = uv_cube(attributes);
  const DrawableMesh drawable = drawable_mesh(cube, attributes);
  std::vector<float> rest;
  for (Eigen::Index i = 0; i < cube.V.rows(); ++i)
    for (int a = 0; a < 3; ++a) rest.push_back(static_cast<float>(cube.V(i, a)));
  RigGltfSummary summary;
  const fs::path path = scratch() / "uv_cube.glb";
  write_file_bytes(path, mesh_glb("cube", rest, Units::Metres, drawable, nullptr, &summary));
  std::set<std::tuple<std::uint32_t, float, float>> distinct;  // (vertex, u, v) of every corner
  for (std::size_t c = 0; c < drawable.triangles.size(); ++c)
    distinct.emplace(drawable.triangles[c], drawable.corner_uvs[2 * c],
                     drawable.corner_uvs[2 * c + 1]);
  EXPECT_EQ(summary.seam_copies, distinct.size() - 8);
  EXPECT_GT(summary.seam_copies, 0u);
  const MeshRead r = read_mesh(path);
  EXPECT_EQ(r.welded, r.file_vertices - 8);
  ASSERT_EQ(r.mesh.vertex_count(), 8u);
  EXPECT_EQ(r.mesh.V, cube.V) << "the stream's vertices in the stream's order";
  // Triangles (glTF has no quads), parts in order with their names, UVs per corner.
  ASSERT_EQ(r.mesh.face_count(), drawable.triangle_count());
  EXPECT_EQ(r.attributes.part_names, (std::vector<std::string>{"Skin", "Eyes"}));
  ASSERT_EQ(r.attributes.corner_uvs.size(), drawable.corner_uvs.size());
  for (std::size_t c = 0; c < r.mesh.corners.size(); ++c) {
    ASSERT_EQ(static_cast<std::uint32_t>(r.mesh.corners[c]), drawable.triangles[c]);
    ASSERT_FLOAT_EQ(r.attributes.corner_uvs[2 * c], drawable.corner_uvs[2 * c]);
    ASSERT_NEAR(r.attributes.corner_uvs[2 * c + 1], drawable.corner_uvs[2 * c + 1], 1.2e-7)
        << "v, through glTF's 1 - v";
  }
  for (std::size_t t = 0; t < drawable.triangle_count(); ++t)
    EXPECT_EQ(r.attributes.face_parts[t], t < 8 ? 0u : 1u);
}

/// `glb` with its `_STREAM_VERTEX` attribute renamed (same length): a GLB of another
/// writer, split at its seams, its primitives sharing one vertex array.
std::vector<std::uint8_t> without_stream_attribute(std::vector<std::uint8_t> glb) {
  const std::string name = "_STREAM_VERTEX";
  const auto at = std::search(glb.begin(), glb.end(), name.begin(), name.end());
  EXPECT_NE(at, glb.end());
  if (at != glb.end()) at[name.size() - 1] = 'Y';  // "_STREAM_VERTEY"
  return glb;
}

TEST(MeshImport, AnotherWritersGlbIsWeldedAtEqualPositions) {
  MeshAttributes attributes;
  const PolygonMesh cube = uv_cube(attributes);
  const DrawableMesh drawable = drawable_mesh(cube, attributes);
  std::vector<float> rest;
  for (Eigen::Index i = 0; i < cube.V.rows(); ++i)
    for (int a = 0; a < 3; ++a) rest.push_back(static_cast<float>(cube.V(i, a)));
  const fs::path path = scratch() / "foreign_cube.glb";
  write_file_bytes(path, without_stream_attribute(mesh_glb("cube", rest, Units::Metres, drawable)));
  const MeshRead welded = read_mesh(path);
  EXPECT_EQ(welded.reader.find("_STREAM_VERTEX"), std::string::npos) << welded.reader;
  ASSERT_EQ(welded.mesh.vertex_count(), 8u);
  EXPECT_EQ(welded.mesh.V, cube.V) << "the copies follow the 8: first occurrences keep the order";
  for (std::size_t c = 0; c < welded.mesh.corners.size(); ++c)
    ASSERT_EQ(static_cast<std::uint32_t>(welded.mesh.corners[c]), drawable.triangles[c]);
  MeshReadOptions none;
  none.weld = MeshWeld::None;
  const MeshRead split = read_mesh(path, none);
  EXPECT_EQ(split.mesh.vertex_count(), welded.file_vertices) << "one array for both parts";
  EXPECT_GT(split.mesh.vertex_count(), 8u);
}

TEST(MeshImport, WeldingJoinsTheIctKitsDistinctVerticesAtEqualPositions) {
  // Why a GLB of export is read through _STREAM_VERTEX and not welded: the kit has
  // distinct vertices at equal positions (between its parts), which a weld joins.
  const Rig rig = test::ict_rig(true);
  const fs::path path = scratch() / "foreign_target_a.glb";
  write_file_bytes(path, without_stream_attribute(rig_glb(rig)));
  const MeshRead r = read_mesh(path);
  std::cout << "target_a welded at equal positions: " << r.mesh.vertex_count() << " of "
            << rig.vertex_count << " vertices\n";
  EXPECT_LT(r.mesh.vertex_count(), rig.vertex_count);
  EXPECT_EQ(r.mesh.face_count(), rig.mesh->triangle_count());
}

TEST(MeshImport, FbxUnitScaleFactorIsTheUnit) {
  // An FBX written by Assimp's exporter from a PLY of the quad cube: Assimp writes the
  // scene's "UnitScaleFactor" metadata (cm per unit) into the FBX's global settings.
  MeshAttributes attributes;
  const PolygonMesh cube = uv_cube(attributes);
  const fs::path ply = scratch() / "cube.ply";
  write_ply(ply, cube);
  for (const auto& [factor, expected] :
       {std::pair{100.0, Units::Metres}, std::pair{0.1, Units::Millimetres}}) {
    Assimp::Importer importer;
    const aiScene* scene = importer.ReadFile(ply.string(), 0);
    ASSERT_NE(scene, nullptr) << importer.GetErrorString();
    aiScene* editable = const_cast<aiScene*>(scene);
    if (editable->mMetaData == nullptr) editable->mMetaData = new aiMetadata();
    editable->mMetaData->Add("UnitScaleFactor", factor);
    const fs::path fbx = scratch() / ("cube_" + std::to_string(factor) + ".fbx");
    Assimp::Exporter exporter;
    // ASCII FBX: Assimp 5.2 cannot read back its own binary FBX ("FBX-Tokenize ... block
    // offset is out of range").
    ASSERT_EQ(exporter.Export(scene, "fbxa", fbx.string()), AI_SUCCESS)
        << exporter.GetErrorString();
    const MeshRead r = read_mesh(fbx);
    EXPECT_EQ(r.units, expected) << r.units_source;
    EXPECT_TRUE(r.is_unit_stated);
    EXPECT_EQ(r.mesh.vertex_count(), 8u);
    EXPECT_EQ(r.mesh.face_count(), 6u) << "FBX keeps the quads";
  }
}

TEST(MeshImport, UnusableFilesAreRefusedNamingWhy) {
  const fs::path empty = scratch() / "empty.glb";
  write_text(empty, "");
  EXPECT_NE(read_error(empty).find("Assimp"), std::string::npos) << read_error(empty);

  const fs::path points = scratch() / "points.ply";
  write_text(points,
             "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
             "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n");
  const std::string no_faces = read_error(points);
  EXPECT_NE(no_faces.find("no faces"), std::string::npos) << no_faces;

  const fs::path scene = scratch() / "no_mesh.gltf";
  write_text(scene, R"({"asset": {"version": "2.0"}, "scenes": [{"nodes": []}], "scene": 0})");
  const std::string no_mesh = read_error(scene);
  EXPECT_NE(no_mesh.find("no mesh"), std::string::npos) << no_mesh;

  EXPECT_THROW(read_mesh(scratch() / "missing.glb"), IoError);
  EXPECT_EQ(parse_mesh_weld("seams"), std::nullopt);
}

}  // namespace
}  // namespace facerelay::mesh_io
