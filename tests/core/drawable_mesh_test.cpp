#include "core/drawable_mesh.h"

#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/obj.h"
#include "core/ply.h"
#include "test_data.h"

namespace facerelay {
namespace {

void write_text(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

PolygonMesh square_and_pentagon() {
  PolygonMesh mesh;
  mesh.V.resize(9, 3);
  for (int i = 0; i < 9; ++i) mesh.V.row(i) << i, 2 * i, 3 * i;
  const std::vector<int> quad{0, 1, 2, 3};
  const std::vector<int> pentagon{4, 5, 6, 7, 8};
  mesh.add_face(quad);
  mesh.add_face(pentagon);
  return mesh;
}

TEST(DrawableMesh, QuadAndPentagonAreFannedFromTheirFirstCorner) {
  const DrawableMesh d = drawable_mesh(square_and_pentagon());
  EXPECT_EQ(d.vertex_count, 9u);
  const std::vector<std::uint32_t> want{0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7, 4, 7, 8};
  EXPECT_EQ(d.triangles, want);
  EXPECT_TRUE(d.corner_uvs.empty());
  EXPECT_TRUE(d.normals.empty());
  ASSERT_EQ(d.parts.size(), 1u);
  EXPECT_EQ(d.parts[0], (DrawablePart{"", 0, 5}));
}

TEST(DrawableMesh, CornerUvsFollowTheirCorners) {
  PolygonMesh mesh = square_and_pentagon();
  MeshAttributes a;
  for (std::size_t c = 0; c < mesh.corners.size(); ++c) {
    a.corner_uvs.push_back(static_cast<float>(c));
    a.corner_uvs.push_back(static_cast<float>(c) + 0.5f);
  }
  const DrawableMesh d = drawable_mesh(mesh, a);
  ASSERT_EQ(d.corner_uvs.size(), 6 * d.triangle_count());
  // Triangle 1 is corners (0, 2, 3) of the quad; triangle 4 corners (0, 3, 4) of the
  // pentagon, whose corners are 4 … 8 of the flat list.
  const std::vector<float> t1(d.corner_uvs.begin() + 6, d.corner_uvs.begin() + 12);
  EXPECT_EQ(t1, (std::vector<float>{0, 0.5f, 2, 2.5f, 3, 3.5f}));
  const std::vector<float> t4(d.corner_uvs.begin() + 24, d.corner_uvs.begin() + 30);
  EXPECT_EQ(t4, (std::vector<float>{4, 4.5f, 7, 7.5f, 8, 8.5f}));
}

TEST(DrawableMesh, PartsAreRunsOfEqualMaterial) {
  PolygonMesh mesh;
  mesh.V.resize(4, 3);
  mesh.V.setZero();
  const std::vector<int> tri{0, 1, 2};
  const std::vector<int> quad{0, 1, 2, 3};
  mesh.add_face(tri);   // skin
  mesh.add_face(quad);  // skin
  mesh.add_face(tri);   // teeth
  mesh.add_face(quad);  // skin again
  MeshAttributes a;
  a.part_names = {"skin", "teeth"};
  a.face_parts = {0, 0, 1, 0};
  const DrawableMesh d = drawable_mesh(mesh, a);
  ASSERT_EQ(d.parts.size(), 3u);
  EXPECT_EQ(d.parts[0], (DrawablePart{"skin", 0, 3}));
  EXPECT_EQ(d.parts[1], (DrawablePart{"teeth", 3, 1}));
  EXPECT_EQ(d.parts[2], (DrawablePart{"skin", 4, 2}));
}

TEST(DrawableMesh, AttributesThatDoNotFitAreRefused) {
  const PolygonMesh mesh = square_and_pentagon();
  MeshAttributes uvs;
  uvs.corner_uvs = {0.0f, 1.0f};
  EXPECT_THROW(drawable_mesh(mesh, uvs), InvalidInputError);
  MeshAttributes parts;
  parts.part_names = {"a"};
  parts.face_parts = {0, 1};
  EXPECT_THROW(drawable_mesh(mesh, parts), InvalidInputError);
  DrawableMesh d = drawable_mesh(mesh);
  d.triangles[4] = 9;
  EXPECT_THROW(d.check("test"), InvalidInputError);
}

TEST(DrawableMesh, ObjWithUvsNormalsAndMaterials) {
  test::ScratchDir dir("drawable_mesh_obj");
  const auto path = dir.path() / "mixed.obj";
  write_text(path,
             "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\n"
             "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.25\n"
             "vn 0 0 1\nvn 0 0 -1\n"
             "usemtl M_Skin\n"
             "f 1/1/1 2/2/1 3/3/1 4/4/1\n"
             "usemtl M_Teeth\r\n"
             "f 2/5/2 5/2/2 3/1/2\n");
  MeshAttributes a;
  const PolygonMesh mesh = read_obj(path, &a);
  ASSERT_EQ(a.corner_uvs.size(), 14u);
  ASSERT_EQ(a.normals.size(), 15u);
  const DrawableMesh d = drawable_mesh(mesh, a);
  EXPECT_EQ(d.triangles, (std::vector<std::uint32_t>{0, 1, 2, 0, 2, 3, 1, 4, 2}));
  // Triangle 1 = corners 1, 3, 4 of the quad: vt 1, 3, 4.
  EXPECT_EQ(std::vector<float>(d.corner_uvs.begin() + 6, d.corner_uvs.begin() + 12),
            (std::vector<float>{0, 0, 1, 1, 0, 1}));
  EXPECT_EQ(std::vector<float>(d.corner_uvs.begin() + 12, d.corner_uvs.end()),
            (std::vector<float>{0.5f, 0.25f, 1, 0, 0, 0}));
  // Vertex 0 only in the +z face, vertex 4 only in the −z one, vertex 1 in both: no mean.
  EXPECT_FLOAT_EQ(a.normals[2], 1.0f);
  EXPECT_FLOAT_EQ(a.normals[14], -1.0f);
  EXPECT_FLOAT_EQ(a.normals[5], 0.0f);
  ASSERT_EQ(d.parts.size(), 2u);
  EXPECT_EQ(d.parts[0], (DrawablePart{"M_Skin", 0, 2}));
  EXPECT_EQ(d.parts[1], (DrawablePart{"M_Teeth", 2, 1}));
}

TEST(DrawableMesh, ObjWithGroupsOnlyAndNoUvs) {
  test::ScratchDir dir("drawable_mesh_groups");
  const auto path = dir.path() / "groups.obj";
  write_text(path, "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\ng lid\nf 3 2 1\n");
  MeshAttributes a;
  const DrawableMesh d = drawable_mesh(read_obj(path, &a), a);
  EXPECT_TRUE(d.corner_uvs.empty());
  EXPECT_TRUE(d.normals.empty());
  ASSERT_EQ(d.parts.size(), 2u);
  EXPECT_EQ(d.parts[0], (DrawablePart{"", 0, 1}));
  EXPECT_EQ(d.parts[1], (DrawablePart{"lid", 1, 1}));
}

TEST(DrawableMesh, WrittenObjReadsBackWithItsUvsNormalsAndParts) {
  PolygonMesh mesh = square_and_pentagon();
  MeshAttributes a;
  for (std::size_t c = 0; c < mesh.corners.size(); ++c) {
    a.corner_uvs.push_back(0.25f * static_cast<float>(c));
    a.corner_uvs.push_back(0.5f);
  }
  a.normals.assign(27, 0.0f);
  for (std::size_t v = 0; v < 9; ++v) a.normals[3 * v + v % 3] = 1.0f;
  a.part_names = {"M_Quad", "M_Pentagon"};
  a.face_parts = {0, 1};
  const DrawableMesh d = drawable_mesh(mesh, a);
  test::ScratchDir dir("drawable_mesh_write");
  write_obj(dir.path() / "out.obj", mesh.V, d);
  MeshAttributes b;
  const PolygonMesh back = read_obj(dir.path() / "out.obj", &b);
  EXPECT_EQ(back.V, mesh.V);
  EXPECT_EQ(back.face_count(), d.triangle_count());
  EXPECT_TRUE(drawable_mesh(back, b) == d);
  EXPECT_THROW(write_obj(dir.path() / "short.obj", mesh.V.topRows(8), d), InvalidInputError);
}

TEST(DrawableMesh, PlyWithNormalsAndUvs) {
  test::ScratchDir dir("drawable_mesh_ply");
  const std::string header =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nproperty float nx\nproperty float ny\nproperty float nz\n"
      "property float s\nproperty float t\n";
  const std::string vertices =
      "0 0 0 0 0 2 0 0\n1 0 0 0 0 2 1 0\n1 1 0 0 0 2 1 1\n0 1 0 0 0 2 0 1\n";
  // Per-vertex s t: each corner takes its vertex's.
  write_text(dir.path() / "vertex_uvs.ply",
             header + "element face 1\nproperty list uchar int vertex_indices\nend_header\n" +
                 vertices + "4 0 1 2 3\n");
  MeshAttributes a;
  const DrawableMesh d = drawable_mesh(read_ply(dir.path() / "vertex_uvs.ply", nullptr, &a), a);
  EXPECT_EQ(d.triangles, (std::vector<std::uint32_t>{0, 1, 2, 0, 2, 3}));
  EXPECT_EQ(d.corner_uvs, (std::vector<float>{0, 0, 1, 0, 1, 1, 0, 0, 1, 1, 0, 1}));
  ASSERT_EQ(d.normals.size(), 12u);
  EXPECT_FLOAT_EQ(d.normals[2], 1.0f);  // normalized
  // A face list texcoord (MeshLab's) wins over the vertices' s t.
  write_text(dir.path() / "face_uvs.ply",
             header +
                 "element face 1\nproperty list uchar int vertex_indices\n"
                 "property list uchar float texcoord\nend_header\n" +
                 vertices + "3 0 1 2 6 0.5 0.5 0.25 0.25 0.75 0.75\n");
  MeshAttributes b;
  read_ply(dir.path() / "face_uvs.ply", nullptr, &b);
  EXPECT_EQ(b.corner_uvs, (std::vector<float>{0.5f, 0.5f, 0.25f, 0.25f, 0.75f, 0.75f}));
  EXPECT_TRUE(b.face_parts.empty());
}

TEST(DrawableMesh, IctNeutral) {
  MeshAttributes a;
  const PolygonMesh mesh = read_obj(test::ict_kit() / "generic_neutral_mesh.obj", &a);
  const DrawableMesh d = drawable_mesh(mesh, a);
  std::size_t want = 0;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) want += mesh.face(f).size() - 2;
  EXPECT_GT(want, mesh.face_count());  // the kit has quads
  EXPECT_EQ(d.triangle_count(), want);
  EXPECT_EQ(d.vertex_count, mesh.vertex_count());
  for (const std::uint32_t v : d.triangles) ASSERT_LT(v, d.vertex_count);
  EXPECT_EQ(d.corner_uvs.size(), 6 * d.triangle_count());
  EXPECT_TRUE(d.normals.empty());  // the kit's OBJ has no vn
  std::set<std::string> names;
  for (const DrawablePart& p : d.parts) names.insert(p.name);
  EXPECT_TRUE(names.count("M_Face"));
  EXPECT_TRUE(names.count("M_Teeth"));
  EXPECT_EQ(names.size(), d.parts.size());  // the kit groups each material's faces
  EXPECT_EQ(d.parts.back().first_triangle + d.parts.back().triangle_count, d.triangle_count());
}

}  // namespace
}  // namespace facerelay
