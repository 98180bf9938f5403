#include "core/surface_preparation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/mesh_topology.h"
#include "core/obj.h"
#include "test_data.h"

namespace facerelay {
namespace {

// A unit cube of outward quads without its top (z = 1) face: one square hole.
PolygonMesh open_box() {
  PolygonMesh mesh;
  mesh.V.resize(8, 3);
  for (int i = 0; i < 8; ++i) mesh.V.row(i) << (i & 1), (i >> 1) & 1, (i >> 2) & 1;
  const int quads[5][4] = {{0, 2, 3, 1}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) mesh.add_face(std::vector<int>(q, q + 4));
  return mesh;
}

// An n by n quad torus (closed, genus 1).
PolygonMesh torus(int n) {
  PolygonMesh mesh;
  mesh.V.resize(n * n, 3);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      double u = 2 * 3.14159265358979 * i / n, v = 2 * 3.14159265358979 * j / n;
      mesh.V.row(i * n + j) << (2 + std::cos(v)) * std::cos(u), (2 + std::cos(v)) * std::sin(u), std::sin(v);
    }
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      mesh.add_face(std::vector<int>{i * n + j, ((i + 1) % n) * n + j, ((i + 1) % n) * n + (j + 1) % n,
                                     i * n + (j + 1) % n});
  return mesh;
}

// Signed volume of a closed triangle mesh: positive when its faces point outward.
double signed_volume(const Vertices& V, const Triangles& F) {
  double volume = 0;
  for (Eigen::Index t = 0; t < F.rows(); ++t) {
    Eigen::Vector3d a = V.row(F(t, 0)), b = V.row(F(t, 1)), c = V.row(F(t, 2));
    volume += a.dot(b.cross(c)) / 6;
  }
  return volume;
}

TEST(SurfacePreparation, OpenBoxGetsCentreCap) {
  PolygonMesh box = open_box();
  PreparedSurface s = prepare_surface(box, std::vector<int>{0});
  EXPECT_EQ(s.skin_vertex_count, 8);
  EXPECT_EQ(s.V.rows(), 9);
  EXPECT_EQ(s.skin_triangle_count, 10);
  EXPECT_EQ(s.F.rows(), 14);
  ASSERT_EQ(s.holes.size(), 1u);
  EXPECT_EQ(s.holes[0].size(), 4u);
  EXPECT_EQ(s.cap_centre[0], 8);
  EXPECT_TRUE(s.is_closed());
  EXPECT_TRUE(s.is_cap_vertex(8));
  EXPECT_FALSE(s.is_cap_vertex(7));
  EXPECT_TRUE(s.is_cap_triangle(10));
  EXPECT_EQ(s.input_vertex[8], -1);
  EXPECT_EQ(s.source_face[13], -1);
  EXPECT_EQ(s.source_face[0], 0);
  EXPECT_TRUE((s.V.row(8) - Eigen::RowVector3d(0.5, 0.5, 1)).norm() < 1e-15);
  EXPECT_EQ(euler_characteristic(s.F, 9), 2);
  EXPECT_TRUE(is_manifold(s.F));
  EXPECT_TRUE(boundary_loops(s.F).empty());
  EXPECT_NEAR(signed_volume(s.V, s.F), 1.0, 1e-12);  // caps keep the outward orientation
}

TEST(SurfacePreparation, LoopFanAddsNoVertex) {
  SurfacePreparationOptions options;
  options.default_cap = HoleCap::loop_fan;
  PreparedSurface s = prepare_surface(open_box(), {}, options);
  EXPECT_EQ(s.V.rows(), 8);
  EXPECT_EQ(s.F.rows(), 12);
  EXPECT_EQ(s.cap_centre[0], -1);
  EXPECT_EQ(euler_characteristic(s.F, 8), 2);
  EXPECT_NEAR(signed_volume(s.V, s.F), 1.0, 1e-12);
}

TEST(SurfacePreparation, RequestedHoleStaysOpen) {
  SurfacePreparationOptions options;
  options.requests.push_back({5, HoleCap::open});  // vertex 5 is on the top rim
  PreparedSurface s = prepare_surface(open_box(), {}, options);
  EXPECT_FALSE(s.is_closed());
  EXPECT_EQ(s.V.rows(), 8);
  EXPECT_EQ(s.F.rows(), 10);
  EXPECT_EQ(boundary_loops(s.F).size(), 1u);

  options.requests = {{0, HoleCap::open}};  // vertex 0 is on no hole
  EXPECT_THROW(prepare_surface(open_box(), {}, options), InvalidInputError);
}

TEST(SurfacePreparation, SkinIsThePartWithTheMarkers) {
  PolygonMesh mesh = open_box();
  // A second part: one triangle on vertices 8, 9, 10, and an unused vertex 11.
  mesh.V.conservativeResize(12, 3);
  mesh.V.bottomRows(4).setRandom();
  mesh.add_face(std::vector<int>{8, 9, 10});
  PreparedSurface s = prepare_surface(mesh, std::vector<int>{3, 6});
  EXPECT_EQ(s.skin_vertex_count, 8);
  EXPECT_EQ(s.surface_vertex[9], -1);
  EXPECT_EQ(s.surface_vertex[6], 6);

  PreparedSurface triangle = prepare_surface(mesh, std::vector<int>{9});
  EXPECT_EQ(triangle.skin_vertex_count, 3);
  EXPECT_EQ(triangle.input_vertex[0], 8);
  EXPECT_EQ(triangle.F.rows(), 4);  // the triangle and its three-triangle cap: a double cone

  EXPECT_THROW(prepare_surface(mesh, std::vector<int>{3, 9}), InvalidInputError);
  EXPECT_THROW(prepare_surface(mesh, std::vector<int>{11}), InvalidInputError);
  EXPECT_THROW(prepare_surface(mesh, std::vector<int>{12}), InvalidInputError);
}

TEST(SurfacePreparation, TorusIsRejectedWithItsGenus) {
  try {
    prepare_surface(torus(6), {});
    FAIL() << "no throw";
  } catch (const InvalidInputError& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("Euler characteristic 0"), std::string::npos) << message;
    EXPECT_NE(message.find("genus 1"), std::string::npos) << message;
  }
}

TEST(SurfacePreparation, NonManifoldSkinIsRejectedInInputNumbering) {
  PolygonMesh mesh = open_box();
  mesh.add_face(std::vector<int>{0, 2, 7});  // a fin on edge (0, 2): three faces
  try {
    prepare_surface(mesh, {});
    FAIL() << "no throw";
  } catch (const InvalidInputError& error) {
    EXPECT_NE(std::string(error.what()).find("edge (0, 2)"), std::string::npos) << error.what();
  }
}

TEST(SurfacePreparation, IctSkinCappedAtTheNeckIsASphere) {
  const PolygonMesh head = read_obj(test::ict_kit() / "generic_neutral_mesh.obj");
  // Four ict39 markers: FH_R, FH_C, FH_L, NOSE_BRIDGE (markers/ict39.json).
  const std::vector<int> markers{348, 1643, 2589, 971};
  PreparedSurface s = prepare_surface(head, markers);
  EXPECT_EQ(s.skin_vertex_count, 14062);
  EXPECT_EQ(s.input_vertex[14061], 14061);
  EXPECT_EQ(s.surface_vertex[14062], -1);
  ASSERT_EQ(s.holes.size(), 1u);  // the neck
  EXPECT_EQ(s.V.rows(), 14063);
  EXPECT_EQ(s.F.rows(), s.skin_triangle_count + static_cast<Eigen::Index>(s.holes[0].size()));
  EXPECT_EQ(euler_characteristic(s.F, 14063), 2);
  EXPECT_TRUE(is_manifold(s.F));
  EXPECT_GT(signed_volume(s.V, s.F), 0.0);  // outward

  // Leaving the neck open instead keeps the disk.
  SurfacePreparationOptions options;
  options.requests.push_back({s.input_vertex[s.holes[0][0]], HoleCap::open});
  PreparedSurface disk = prepare_surface(head, markers, options);
  EXPECT_EQ(disk.V.rows(), 14062);
  EXPECT_EQ(euler_characteristic(disk.F, 14062), 1);
  EXPECT_FALSE(disk.is_closed());

  // The face and head alone (vertices 0–11247): four holes, all capped.
  PolygonMesh face;
  face.V = head.V;
  for (std::size_t f = 0; f < head.face_count(); ++f) {
    auto corners = head.face(f);
    if (std::all_of(corners.begin(), corners.end(), [](int v) { return v <= 11247; })) face.add_face(corners);
  }
  PreparedSurface face_surface = prepare_surface(face, markers);
  EXPECT_EQ(face_surface.holes.size(), 4u);
  EXPECT_EQ(face_surface.V.rows(), 11248 + 4);
  EXPECT_EQ(euler_characteristic(face_surface.F, 11252), 2);

  // The same surface by excluding the mouth and eye sockets from the whole head.
  SurfacePreparationOptions without_sockets;
  for (int v = 11248; v <= 14061; ++v) without_sockets.excluded_vertices.push_back(v);
  PreparedSurface excluded = prepare_surface(head, markers, without_sockets);
  EXPECT_EQ(excluded.V, face_surface.V);
  EXPECT_EQ(excluded.F, face_surface.F);
  EXPECT_EQ(excluded.surface_vertex[11248], -1);
  EXPECT_EQ(excluded.surface_vertex[11247], 11247);
  std::vector<std::size_t> sizes;
  for (const auto& hole : excluded.holes) sizes.push_back(hole.size());
  EXPECT_NE(std::find(sizes.begin(), sizes.end(), 74u), sizes.end()) << "no 74-vertex mouth hole";
  // Source faces name the input's faces: every corner of the face is in the triangle's set.
  for (Eigen::Index t = 0; t < excluded.skin_triangle_count; t += 997) {
    auto corners = head.face(static_cast<std::size_t>(excluded.source_face[t]));
    for (int k = 0; k < 3; ++k)
      EXPECT_NE(std::find(corners.begin(), corners.end(), excluded.input_vertex[excluded.F(t, k)]), corners.end());
  }
  without_sockets.excluded_vertices.push_back(348);
  EXPECT_THROW(prepare_surface(head, markers, without_sockets), InvalidInputError);
}

}  // namespace
}  // namespace facerelay
