#include "core/retopology.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <set>
#include <vector>

#include "core/errors.h"
#include "core/mesh_topology.h"
#include "core/obj.h"
#include "test_data.h"

namespace facerelay {
namespace {

PolygonMesh ict_head() { return read_obj(test::ict_kit() / "generic_neutral_mesh.obj"); }

TEST(Retopology, KeepsEveryInputVertexAtItsPlaceUnderTheNewNumbering) {
  const PolygonMesh head = ict_head();
  const Retopology other = retopologize(head, {.split_fraction = 0.4, .seed = 7});
  const auto input_triangles = static_cast<int>(triangulate(head).F.rows());
  const int split = static_cast<int>(std::llround(0.4 * input_triangles));
  EXPECT_EQ(other.added_vertices, split);
  EXPECT_EQ(other.mesh.vertex_count(), head.vertex_count() + static_cast<std::size_t>(split));
  EXPECT_EQ(other.mesh.face_count(), static_cast<std::size_t>(input_triangles + 2 * split));
  ASSERT_EQ(other.source_face.size(), other.mesh.face_count());
  EXPECT_EQ(*std::max_element(other.source_face.begin(), other.source_face.end()),
            static_cast<int>(head.face_count()) - 1);
  ASSERT_EQ(other.new_vertex.size(), head.vertex_count());
  std::set<int> targets(other.new_vertex.begin(), other.new_vertex.end());
  EXPECT_EQ(targets.size(), head.vertex_count());  // a permutation: no two share a vertex
  int moved = 0;
  for (std::size_t v = 0; v < head.vertex_count(); ++v) {
    const auto old_row = static_cast<Eigen::Index>(v);
    EXPECT_EQ(other.mesh.V.row(other.new_vertex[v]), head.V.row(old_row));
    moved += other.new_vertex[v] != static_cast<int>(v);
  }
  EXPECT_GT(moved, static_cast<int>(head.vertex_count()) * 9 / 10);  // really renumbered
}

TEST(Retopology, TheSurfaceKeepsItsTopologyAndWinding) {
  const PolygonMesh head = ict_head();
  const Retopology other = retopologize(head, {.split_fraction = 0.4, .seed = 3});
  EXPECT_EQ(connected_components(other.mesh).count, connected_components(head).count);
  EXPECT_TRUE(is_manifold(other.mesh));
  EXPECT_EQ(euler_characteristic(other.mesh), euler_characteristic(head));
  EXPECT_EQ(boundary_loops(other.mesh).size(), boundary_loops(head).size());
}

TEST(Retopology, ASplitTriangleBecomesThreeAroundItsCentroid) {
  PolygonMesh triangle;
  triangle.V.resize(3, 3);
  triangle.V << 0, 0, 0, 3, 0, 0, 0, 3, 0;
  triangle.add_face(std::vector<int>{0, 1, 2});
  const Retopology other =
      retopologize(triangle, {.split_fraction = 1.0, .shuffle_vertices = false});
  ASSERT_EQ(other.mesh.vertex_count(), 4u);
  EXPECT_EQ(other.mesh.V.row(3), Eigen::RowVector3d(1, 1, 0));
  ASSERT_EQ(other.mesh.face_count(), 3u);
  for (std::size_t f = 0; f < 3; ++f) {  // each keeps the input's counter-clockwise winding
    const auto c = other.mesh.face(f);
    const Eigen::Vector3d a = other.mesh.V.row(c[0]), b = other.mesh.V.row(c[1]),
                          d = other.mesh.V.row(c[2]);
    EXPECT_GT((b - a).cross(d - a).z(), 0.0) << "face " << f;
  }
  const Retopology none = retopologize(triangle, {.split_fraction = 0.0});
  EXPECT_EQ(none.mesh.vertex_count(), 3u);
  EXPECT_EQ(none.mesh.face_count(), 1u);
}

TEST(Retopology, AFractionOutsideZeroToOneIsRefused) {
  PolygonMesh empty;
  EXPECT_THROW(retopologize(empty, {.split_fraction = 1.5}), InvalidInputError);
  EXPECT_THROW(retopologize(empty, {.split_fraction = -0.1}), InvalidInputError);
}

TEST(Retopology, MidpointSubdivisionMakesFourTrianglesOfEachWithSharedMidpoints) {
  MeshAttributes attributes;
  const PolygonMesh head = read_obj(test::ict_kit() / "generic_neutral_mesh.obj", &attributes);
  const Retopology fine = subdivide_midpoints(head);
  const Triangulation coarse = triangulate(head);
  const auto edges = vertex_adjacency(head).neighbours.size() / 2;  // quads' diagonals too
  EXPECT_EQ(fine.mesh.face_count(), 4 * static_cast<std::size_t>(coarse.F.rows()));
  // One midpoint per edge of the triangulation: its edges are the polygons' plus one
  // diagonal per quad.
  const std::size_t diagonals = static_cast<std::size_t>(coarse.F.rows()) - head.face_count();
  EXPECT_EQ(fine.mesh.vertex_count(), head.vertex_count() + edges + diagonals);
  EXPECT_EQ(euler_characteristic(fine.mesh), euler_characteristic(head));
  EXPECT_TRUE(is_manifold(fine.mesh));
  EXPECT_EQ(fine.mesh.V.topRows(head.V.rows()), head.V);
  // Every added vertex is the midpoint of two input vertices it is joined to.
  const VertexAdjacency ring = vertex_adjacency(fine.mesh);
  for (Eigen::Index v = head.V.rows(); v < fine.mesh.V.rows(); v += 997) {
    std::vector<int> ends;
    for (const int w : ring.of(static_cast<std::size_t>(v))) {
      if (w < head.V.rows()) ends.push_back(w);
    }
    ASSERT_EQ(ends.size(), 2u) << "vertex " << v;
    EXPECT_LT((fine.mesh.V.row(v) - 0.5 * (head.V.row(ends[0]) + head.V.row(ends[1]))).norm(),
              1e-12);
  }
  const MeshAttributes parts = carried_parts(attributes, fine);
  EXPECT_EQ(parts.part_names, attributes.part_names);
  ASSERT_EQ(parts.face_parts.size(), fine.mesh.face_count());
  for (std::size_t f = 0; f < fine.mesh.face_count(); f += 1013) {
    EXPECT_EQ(parts.face_parts[f],
              attributes.face_parts[static_cast<std::size_t>(fine.source_face[f])]);
  }
}

}  // namespace
}  // namespace facerelay
