#include "core/mesh_topology.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <set>
#include <utility>
#include <vector>

#include "core/errors.h"
#include "core/obj.h"
#include "test_data.h"

namespace facerelay {
namespace {

// A unit cube of six outward quads (counter-clockwise seen from outside).
PolygonMesh cube() {
  PolygonMesh mesh;
  mesh.V.resize(8, 3);
  for (int i = 0; i < 8; ++i) mesh.V.row(i) << (i & 1), (i >> 1) & 1, (i >> 2) & 1;
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) mesh.add_face(std::vector<int>(q, q + 4));
  return mesh;
}

// An n by n grid of quads in the plane z = 0: a disk with one boundary loop.
PolygonMesh grid(int n) {
  PolygonMesh mesh;
  mesh.V.resize((n + 1) * (n + 1), 3);
  for (int y = 0; y <= n; ++y)
    for (int x = 0; x <= n; ++x) mesh.V.row(y * (n + 1) + x) << x, y, 0;
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      int a = y * (n + 1) + x;
      mesh.add_face(std::vector<int>{a, a + 1, a + n + 2, a + n + 1});
    }
  return mesh;
}

std::set<std::pair<int, int>> undirected_edges(const Triangles& F) {
  std::set<std::pair<int, int>> edges;
  for (Eigen::Index t = 0; t < F.rows(); ++t)
    for (int k = 0; k < 3; ++k) {
      int a = F(t, k), b = F(t, (k + 1) % 3);
      edges.emplace(std::min(a, b), std::max(a, b));
    }
  return edges;
}

TEST(MeshTopology, QuadSplitsAlongShorterDiagonal) {
  PolygonMesh mesh;
  mesh.V.resize(4, 3);
  // A rhombus: diagonal 0–2 has length 4, diagonal 1–3 length 2.
  mesh.V << -2, 0, 0, 0, -1, 0, 2, 0, 0, 0, 1, 0;
  mesh.add_face(std::vector<int>{0, 1, 2, 3});
  Triangulation t = triangulate(mesh);
  ASSERT_EQ(t.F.rows(), 2);
  EXPECT_TRUE(undirected_edges(t.F).count({1, 3}));
  EXPECT_FALSE(undirected_edges(t.F).count({0, 2}));
  EXPECT_EQ(t.source_face, (std::vector<int>{0, 0}));
  // Winding kept: both triangles face +z like the quad.
  for (int r = 0; r < 2; ++r) {
    Eigen::Vector3d a = mesh.V.row(t.F(r, 0)), b = mesh.V.row(t.F(r, 1)), c = mesh.V.row(t.F(r, 2));
    EXPECT_GT((b - a).cross(c - a).z(), 0.0);
  }
}

TEST(MeshTopology, TriangulatedCubeIsClosedSphere) {
  PolygonMesh mesh = cube();
  Triangulation t = triangulate(mesh);
  EXPECT_EQ(t.F.rows(), 12);
  EXPECT_EQ(euler_characteristic(mesh), 2);
  EXPECT_EQ(euler_characteristic(t.F, 8), 2);
  EXPECT_TRUE(boundary_loops(mesh).empty());
  EXPECT_TRUE(boundary_loops(t.F).empty());
  EXPECT_TRUE(is_manifold(mesh));
  EXPECT_TRUE(is_manifold(t.F));
  EXPECT_NO_THROW(check_manifold(t.F, "test"));
  EXPECT_EQ(connected_components(t.F, 8).count, 1);
}

TEST(MeshTopology, HexagonCutIntoFourTriangles) {
  PolygonMesh mesh;
  mesh.V.resize(6, 3);
  for (int k = 0; k < 6; ++k) mesh.V.row(k) << std::cos(k * std::numbers::pi / 3), std::sin(k * std::numbers::pi / 3), 0;
  mesh.add_face(std::vector<int>{0, 1, 2, 3, 4, 5});
  Triangulation t = triangulate(mesh);
  ASSERT_EQ(t.F.rows(), 4);
  EXPECT_EQ(euler_characteristic(t.F, 6), 1);
  ASSERT_EQ(boundary_loops(t.F).size(), 1u);
  EXPECT_EQ(boundary_loops(t.F)[0], (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_TRUE(is_manifold(t.F));
}

TEST(MeshTopology, GridBoundaryLoopIsOrderedAlongFaceWinding) {
  PolygonMesh mesh = grid(3);
  auto loops = boundary_loops(mesh);
  ASSERT_EQ(loops.size(), 1u);
  EXPECT_EQ(loops[0], (std::vector<int>{0, 1, 2, 3, 7, 11, 15, 14, 13, 12, 8, 4}));
  EXPECT_EQ(euler_characteristic(mesh), 1);
  EXPECT_EQ(boundary_loops(triangulate(mesh).F), loops);
}

TEST(MeshTopology, ComponentsCountUnusedVerticesAsParts) {
  PolygonMesh mesh = cube();
  Vertices V(11, 3);
  V.topRows(8) = mesh.V;
  V.bottomRows(3).setZero();
  mesh.V = V;  // vertices 8, 9, 10 are used by no face
  mesh.add_face(std::vector<int>{9, 10, 8});
  mesh.V.conservativeResize(12, 3);
  mesh.V.row(11).setZero();  // vertex 11 is unused
  auto parts = connected_components(mesh);
  EXPECT_EQ(parts.count, 3);
  EXPECT_EQ(parts.component[0], 0);
  EXPECT_EQ(parts.component[7], 0);
  EXPECT_EQ(parts.component[8], 1);
  EXPECT_EQ(parts.component[10], 1);
  EXPECT_EQ(parts.component[11], 2);
  // χ: cube 2 + triangle 1 + point 1.
  EXPECT_EQ(euler_characteristic(mesh), 4);

  SubMesh part = extract_part(mesh, parts, 1);
  EXPECT_EQ(part.mesh.vertex_count(), 3u);
  EXPECT_EQ(part.old_vertex, (std::vector<int>{8, 9, 10}));
  EXPECT_EQ(part.new_vertex[9], 1);
  EXPECT_EQ(part.new_vertex[0], -1);
  EXPECT_EQ(part.old_face, (std::vector<int>{6}));
  EXPECT_EQ(std::vector<int>(part.mesh.face(0).begin(), part.mesh.face(0).end()),
            (std::vector<int>{1, 2, 0}));
  EXPECT_EQ(extract_part(mesh, parts, 2).mesh.face_count(), 0u);
  EXPECT_THROW(extract_part(mesh, parts, 3), InvalidInputError);
}

TEST(MeshTopology, AdjacencyOfQuadsFollowsEdgesNotDiagonals) {
  PolygonMesh mesh = grid(2);
  VertexAdjacency adjacency = vertex_adjacency(mesh);
  ASSERT_EQ(adjacency.vertex_count(), 9u);
  auto centre = adjacency.of(4);
  EXPECT_EQ(std::vector<int>(centre.begin(), centre.end()), (std::vector<int>{1, 3, 5, 7}));
  auto corner = adjacency.of(0);
  EXPECT_EQ(std::vector<int>(corner.begin(), corner.end()), (std::vector<int>{1, 3}));
  // Symmetric, and twice the edge count in total: E = V − χ + F = 9 − 1 + 4 = 12.
  EXPECT_EQ(adjacency.neighbours.size(), 24u);
  for (std::size_t i = 0; i < 9; ++i)
    for (int j : adjacency.of(i)) {
      auto back = adjacency.of(static_cast<std::size_t>(j));
      EXPECT_TRUE(std::binary_search(back.begin(), back.end(), static_cast<int>(i)));
    }
}

TEST(MeshTopology, EdgeInThreeFacesIsNamed) {
  Triangles F(3, 3);
  F << 0, 1, 2, 1, 0, 3, 0, 1, 4;
  EXPECT_FALSE(is_edge_manifold(F));
  EXPECT_THROW(boundary_loops(F), InvalidInputError);
  try {
    check_manifold(F, "caller");
    FAIL() << "no throw";
  } catch (const InvalidInputError& error) {
    EXPECT_NE(std::string(error.what()).find("caller"), std::string::npos);
    EXPECT_NE(std::string(error.what()).find("edge (0, 1)"), std::string::npos) << error.what();
  }
}

TEST(MeshTopology, InconsistentOrientationIsNotManifold) {
  Triangles F(2, 3);
  F << 0, 1, 2, 0, 1, 3;  // both traverse 0→1
  EXPECT_FALSE(is_edge_manifold(F));
  EXPECT_THROW(check_manifold(F, "test"), InvalidInputError);
}

TEST(MeshTopology, BowtieVertexIsNamed) {
  // Two triangles touching only at vertex 2: edge-manifold, not vertex-manifold.
  Triangles F(2, 3);
  F << 0, 1, 2, 2, 3, 4;
  EXPECT_TRUE(is_edge_manifold(F));
  EXPECT_FALSE(is_manifold(F));
  try {
    check_manifold(F, "test");
    FAIL() << "no throw";
  } catch (const InvalidInputError& error) {
    EXPECT_NE(std::string(error.what()).find("vertex 2"), std::string::npos) << error.what();
  }
  // The bowtie's boundary is still a set of closed loops through vertex 2.
  auto loops = boundary_loops(F);
  std::size_t total = 0;
  for (const auto& loop : loops) total += loop.size();
  EXPECT_EQ(total, 6u);
}

TEST(MeshTopology, OutOfRangeCornerIsRejected) {
  PolygonMesh mesh = grid(1);
  mesh.add_face(std::vector<int>{0, 1, 9});
  EXPECT_THROW(triangulate(mesh), InvalidInputError);
  EXPECT_THROW(connected_components(mesh), InvalidInputError);
  EXPECT_THROW(submesh(mesh, std::vector<int>{5}), InvalidInputError);
}

// The ICT head, loaded once for the suite.
class IctTopology : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { head_ = new PolygonMesh(read_obj(test::ict_kit() / "generic_neutral_mesh.obj")); }
  static void TearDownTestSuite() {
    delete head_;
    head_ = nullptr;
  }
  // Faces whose corners all lie in 0..last.
  static std::vector<int> faces_within(int last) {
    std::vector<int> faces;
    for (std::size_t f = 0; f < head_->face_count(); ++f) {
      auto face = head_->face(f);
      if (std::all_of(face.begin(), face.end(), [&](int v) { return v <= last; }))
        faces.push_back(static_cast<int>(f));
    }
    return faces;
  }
  static PolygonMesh* head_;
};

PolygonMesh* IctTopology::head_ = nullptr;

TEST_F(IctTopology, HeadHasFiftySixParts) {
  ASSERT_EQ(head_->vertex_count(), 26719u);
  auto parts = connected_components(*head_);
  EXPECT_EQ(parts.count, 56);
  // The skin part holds exactly vertices 0..14061.
  for (int v = 0; v <= 14061; ++v) ASSERT_EQ(parts.component[v], 0) << v;
  EXPECT_EQ(std::count(parts.component.begin(), parts.component.end(), 0), 14062);
}

TEST_F(IctTopology, FaceAndHeadHaveFourHoles) {
  SubMesh face = submesh(*head_, faces_within(11247));
  EXPECT_EQ(face.mesh.vertex_count(), 11248u);
  EXPECT_TRUE(is_manifold(face.mesh));
  auto loops = boundary_loops(face.mesh);
  ASSERT_EQ(loops.size(), 4u);
  std::vector<std::size_t> sizes;
  for (const auto& loop : loops) sizes.push_back(loop.size());
  EXPECT_NE(std::find(sizes.begin(), sizes.end(), 74u), sizes.end()) << "no 74-vertex mouth loop";
  EXPECT_EQ(euler_characteristic(face.mesh), 2 - 4);
  Triangulation t = triangulate(face.mesh);
  EXPECT_EQ(boundary_loops(t.F), loops);
  EXPECT_EQ(euler_characteristic(t.F, face.mesh.vertex_count()), -2);
}

TEST_F(IctTopology, SkinPartIsDiskOpenAtTheNeck) {
  auto parts = connected_components(*head_);
  SubMesh skin = extract_part(*head_, parts, parts.component[0]);
  EXPECT_EQ(skin.mesh.vertex_count(), 14062u);
  EXPECT_EQ(skin.old_vertex.back(), 14061);
  EXPECT_EQ(euler_characteristic(skin.mesh), 1);
  EXPECT_NO_THROW(check_manifold(skin.mesh, "skin"));
  auto loops = boundary_loops(skin.mesh);
  ASSERT_EQ(loops.size(), 1u);
  // The neck loop lies in the head-and-neck range 9409..11247.
  for (int v : loops[0]) {
    EXPECT_GE(skin.old_vertex[v], 9409);
    EXPECT_LE(skin.old_vertex[v], 11247);
  }
  Triangulation t = triangulate(skin.mesh);
  EXPECT_EQ(euler_characteristic(t.F, skin.mesh.vertex_count()), 1);
  EXPECT_TRUE(is_manifold(t.F));
}

}  // namespace
}  // namespace facerelay
