// rig_glb / mesh_glb and the GLB container: the ICT rig with the kit's UVs, parts and
// shapes, its GLB read back accessor by accessor; a small mesh for the edge cases.

#include "core/mesh_io/rig_gltf.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "core/errors.h"
#include "gltf_test_support.h"
#include "core/mesh_io/glb.h"

namespace facerelay::mesh_io {
namespace {

TEST(Glb, PadsChunksToFourBytesAndParsesBack) {
  const std::vector<std::uint8_t> glb = glb_bytes({"{}", {1, 2, 3, 4, 5}});
  // 12 header + 8 + "{}  " + 8 + 5 bytes and 3 zeros.
  ASSERT_EQ(glb.size(), 12u + 8u + 4u + 8u + 8u);
  EXPECT_EQ(std::string(glb.begin(), glb.begin() + 4), "glTF");
  EXPECT_EQ(glb[8], glb.size());
  const GlbChunks back = parse_glb(glb);
  EXPECT_EQ(back.json, "{}  ");
  EXPECT_EQ(back.bin, (std::vector<std::uint8_t>{1, 2, 3, 4, 5, 0, 0, 0}));
}

TEST(Glb, BrokenHeadersAreRefusedNamingWhy) {
  std::vector<std::uint8_t> glb = glb_bytes({"{}", {}});
  std::vector<std::uint8_t> magic = glb;
  magic[0] = 'x';
  EXPECT_THROW(parse_glb(magic), InvalidInputError);
  std::vector<std::uint8_t> truncated(glb.begin(), glb.end() - 1);
  try {
    parse_glb(truncated);
    FAIL() << "a truncated GLB was parsed";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("header length"), std::string::npos) << e.what();
  }
}

/// The ICT rig with UVs, normals, parts and three shapes, and its GLB.
class RigGltf : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    rig_ = std::make_unique<Rig>(test::ict_rig(true));
    glb_ = std::make_unique<std::vector<std::uint8_t>>(rig_glb(*rig_, &summary_));
    reader_ = std::make_unique<test::GlbReader>(*glb_);
  }
  static void TearDownTestSuite() {
    reader_.reset();
    glb_.reset();
    rig_.reset();
  }
  static int attribute(const char* name) {
    return reader_->primitive(0)["attributes"][name].get<int>();
  }
  static inline std::unique_ptr<Rig> rig_;
  static inline std::unique_ptr<std::vector<std::uint8_t>> glb_;
  static inline std::unique_ptr<test::GlbReader> reader_;
  static inline RigGltfSummary summary_;
};

TEST_F(RigGltf, StreamVerticesComeFirstInMetresAndSeamCopiesMapBack) {
  const std::size_t V = rig_->vertex_count;
  const std::vector<float> p = reader_->values<float>(attribute("POSITION"));
  ASSERT_EQ(p.size(), 3 * (V + summary_.seam_copies));
  // The kit's UVs have seams (28,911 vt for 26,719 v): copies exist.
  EXPECT_GT(summary_.seam_copies, 0u);
  EXPECT_EQ(summary_.metres_per_unit, 0.01);  // the rig is in cm
  for (std::size_t i = 0; i < 3 * V; ++i) {
    ASSERT_EQ(p[i], static_cast<float>(0.01 * rig_->rest[i])) << "coordinate " << i;
  }
  const std::vector<float> stream = reader_->values<float>(attribute("_STREAM_VERTEX"));
  ASSERT_EQ(stream.size(), V + summary_.seam_copies);
  for (std::size_t g = 0; g < stream.size(); ++g) {
    const auto v = static_cast<std::size_t>(stream[g]);
    if (g < V) {
      ASSERT_EQ(v, g);
    }
    ASSERT_LT(v, V);
    for (std::size_t k = 0; k < 3; ++k) ASSERT_EQ(p[3 * g + k], p[3 * v + k]);
  }
}

TEST_F(RigGltf, OnePrimitivePerPartWithItsTrianglesUvsAndMaterialName) {
  const DrawableMesh& mesh = *rig_->mesh;
  const nlohmann::json& primitives = reader_->json()["meshes"][0]["primitives"];
  ASSERT_EQ(primitives.size(), mesh.parts.size());
  EXPECT_EQ(mesh.parts.size(), 12u);
  const std::vector<float> stream = reader_->values<float>(attribute("_STREAM_VERTEX"));
  const std::vector<float> uvs = reader_->values<float>(attribute("TEXCOORD_0"));
  for (std::size_t p = 0; p < primitives.size(); ++p) {
    const DrawablePart& part = mesh.parts[p];
    const int material = primitives[p]["material"].get<int>();
    EXPECT_EQ(reader_->json()["materials"][material]["name"], part.name);
    EXPECT_EQ(primitives[p]["attributes"], primitives[0]["attributes"]) << "one vertex array";
    const std::vector<std::uint32_t> indices =
        reader_->values<std::uint32_t>(primitives[p]["indices"].get<int>());
    ASSERT_EQ(indices.size(), 3u * part.triangle_count);
    for (std::size_t i = 0; i < indices.size(); ++i) {
      const std::size_t c = 3 * part.first_triangle + i;  // the drawable mesh's corner
      ASSERT_EQ(static_cast<std::uint32_t>(stream[indices[i]]), mesh.triangles[c]);
      ASSERT_EQ(uvs[2 * indices[i]], mesh.corner_uvs[2 * c]);
      ASSERT_EQ(uvs[2 * indices[i] + 1], 1.0f - mesh.corner_uvs[2 * c + 1]) << "glTF's v is 1 - v";
    }
  }
}

TEST_F(RigGltf, ShapesAreMorphTargetsInMetresNamedInExtras) {
  const nlohmann::json& gltf_mesh = reader_->json()["meshes"][0];
  EXPECT_EQ(gltf_mesh["extras"]["targetNames"],
            nlohmann::json({"jawOpen", "eyeBlink_L", "mouthSmile_L"}));
  EXPECT_EQ(gltf_mesh["weights"], nlohmann::json({0.0, 0.0, 0.0}));
  const nlohmann::json& targets = gltf_mesh["primitives"][0]["targets"];
  ASSERT_EQ(targets.size(), 3u);
  const std::size_t V = rig_->vertex_count;
  for (Eigen::Index e = 0; e < 3; ++e) {
    const std::vector<float> d =
        reader_->values<float>(targets[static_cast<std::size_t>(e)]["POSITION"].get<int>());
    ASSERT_EQ(d.size(), 3 * (V + summary_.seam_copies));
    double largest = 0.0;
    for (std::size_t i = 0; i < 3 * V; ++i) {
      const float expected =
          static_cast<float>(0.01 * rig_->shapes->deltas(static_cast<Eigen::Index>(i), e));
      ASSERT_EQ(d[i], expected);
      largest = std::max(largest, std::abs(static_cast<double>(d[i])));
    }
    EXPECT_GT(largest, 1e-3) << "shape " << e << " moves the head by more than a millimetre";
  }
}

TEST_F(RigGltf, NoNormalsWhereTheRigHasNone) {
  ASSERT_TRUE(rig_->mesh->normals.empty());  // the kit's OBJ has no vn
  EXPECT_FALSE(reader_->primitive(0)["attributes"].contains("NORMAL"));
}

TEST(MeshGltf, NormalsAreWrittenUnitLengthAndDroppedWhenOneIsZero) {
  PolygonMesh quad;
  quad.V.resize(4, 3);
  quad.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0;
  const std::vector<int> face = {0, 1, 2, 3};
  quad.add_face(face);
  MeshAttributes attributes;
  attributes.normals = {0, 0, 1, 0, 0, 1, 0, 0.6f, 0.8f, 0, 0, 1};
  DrawableMesh mesh = drawable_mesh(quad, attributes);
  const std::vector<float> rest = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  const test::GlbReader reader(mesh_glb("quad", rest, Units::Metres, mesh));
  const std::vector<float> n =
      reader.values<float>(reader.primitive(0)["attributes"]["NORMAL"].get<int>());
  EXPECT_EQ(n, attributes.normals);
  mesh.normals[11] = 0.0f;  // (0, 0, 0): glTF normals must be unit length
  const test::GlbReader without(mesh_glb("quad", rest, Units::Metres, mesh));
  EXPECT_FALSE(without.primitive(0)["attributes"].contains("NORMAL"));
}

TEST(MeshGltf, WithoutUvsThereAreNoCopiesAndTheStreamAttributeIsTheIdentity) {
  PolygonMesh quad;
  quad.V.resize(4, 3);
  quad.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0;
  const std::vector<int> face = {0, 1, 2, 3};
  quad.add_face(face);
  const DrawableMesh mesh = drawable_mesh(quad);
  const std::vector<float> rest = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  RigGltfSummary summary;
  const test::GlbReader reader(mesh_glb("quad", rest, Units::Millimetres, mesh, nullptr, &summary));
  EXPECT_EQ(summary.seam_copies, 0u);
  EXPECT_EQ(summary.metres_per_unit, 0.001);
  const nlohmann::json& attributes = reader.primitive(0)["attributes"];
  EXPECT_EQ(reader.values<float>(attributes["_STREAM_VERTEX"].get<int>()),
            (std::vector<float>{0, 1, 2, 3}));
  EXPECT_FALSE(attributes.contains("TEXCOORD_0"));
  EXPECT_FALSE(reader.primitive(0).contains("targets"));
  const nlohmann::json& position = reader.json()["accessors"][attributes["POSITION"].get<int>()];
  EXPECT_EQ(position["count"], 4);
  // Bounds of the float data, exactly (0.001 as a float).
  const double mm = static_cast<double>(0.001f);
  EXPECT_EQ(position["max"], nlohmann::json({mm, mm, 0.0}));
  EXPECT_EQ(position["min"], nlohmann::json({0.0, 0.0, 0.0}));
  EXPECT_EQ(reader.values<std::uint32_t>(reader.primitive(0)["indices"].get<int>()),
            (std::vector<std::uint32_t>{0, 1, 2, 0, 2, 3}));
}

TEST(MeshGltf, ABrokenMeshIsRefused) {
  PolygonMesh triangle;
  triangle.V.resize(3, 3);
  triangle.V.setIdentity();
  const std::vector<int> face = {0, 1, 2};
  triangle.add_face(face);
  const DrawableMesh mesh = drawable_mesh(triangle);
  EXPECT_THROW(mesh_glb("short", {0, 0, 0}, Units::Metres, mesh), InvalidInputError);
  Rig no_mesh;
  EXPECT_THROW(rig_glb(no_mesh), InvalidInputError);
}

}  // namespace
}  // namespace facerelay::mesh_io
