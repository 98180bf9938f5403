#include "core/key_mesh.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "core/errors.h"
#include "core/evaluation.h"
#include "core/face_model.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/rig_builder.h"
#include "core/spherical_barycentric.h"
#include "core/spherical_parameterization.h"
#include "core/surface_preparation.h"
#include "spherical_meshes.h"
#include "test_data.h"

namespace facerelay {
namespace {

using Eigen::Vector3d;

Vector3d row(const Vertices& P, int i) { return P.row(i).transpose(); }

std::set<std::set<int>> triangle_sets(const Triangles& T) {
  std::set<std::set<int>> sets;
  for (Eigen::Index t = 0; t < T.rows(); ++t) sets.insert({T(t, 0), T(t, 1), T(t, 2)});
  return sets;
}

/// Each directed edge at most once, and (when `closed`) each with its reverse.
void expect_oriented_surface(const Triangles& T, bool closed) {
  std::map<std::pair<int, int>, int> directed;
  for (Eigen::Index t = 0; t < T.rows(); ++t) {
    for (int j = 0; j < 3; ++j) ++directed[{T(t, j), T(t, (j + 1) % 3)}];
  }
  for (const auto& [edge, uses] : directed) {
    EXPECT_EQ(uses, 1) << edge.first << "->" << edge.second;
    if (closed) {
      EXPECT_TRUE(directed.count({edge.second, edge.first})) << edge.first;
    }
  }
}

/// The empty-circumcircle property: no point strictly inside a triangle's circumcircle.
void expect_delaunay(const Vertices& P, const Triangles& T) {
  for (Eigen::Index t = 0; t < T.rows(); ++t) {
    const SphericalCircle circle =
        spherical_circumcircle(row(P, T(t, 0)), row(P, T(t, 1)), row(P, T(t, 2)));
    for (Eigen::Index i = 0; i < P.rows(); ++i) {
      if (i == T(t, 0) || i == T(t, 1) || i == T(t, 2)) continue;
      EXPECT_GE(angular_distance(circle.centre, row(P, static_cast<int>(i))), circle.radius - 1e-12)
          << "point " << i << " inside the circumcircle of triangle " << t;
    }
  }
}

TEST(SphericalCircumcircle, OctahedronFace) {
  const SphericalCircle c =
      spherical_circumcircle(Vector3d::UnitX(), Vector3d::UnitY(), Vector3d::UnitZ());
  EXPECT_NEAR((c.centre - Vector3d(1, 1, 1).normalized()).norm(), 0.0, 1e-15);
  EXPECT_NEAR(c.radius, std::acos(1.0 / std::sqrt(3.0)), 1e-15);
  // Clockwise: the complementary circle.
  const SphericalCircle cw =
      spherical_circumcircle(Vector3d::UnitX(), Vector3d::UnitZ(), Vector3d::UnitY());
  EXPECT_NEAR(cw.radius, M_PI - c.radius, 1e-15);
  EXPECT_THROW(spherical_circumcircle(Vector3d::UnitX(), Vector3d::UnitX(), Vector3d::UnitY()),
               InvalidInputError);
}

TEST(SphericalDelaunay, OctahedronGivesItsEightFacesOutward) {
  const test::SphereMesh octahedron = test::octahedron();
  const Triangles T = spherical_delaunay(octahedron.V);
  ASSERT_EQ(T.rows(), 8);
  EXPECT_EQ(triangle_sets(T), triangle_sets(octahedron.F));
  for (Eigen::Index t = 0; t < T.rows(); ++t) {
    const Vector3d a = row(octahedron.V, T(t, 0)), b = row(octahedron.V, T(t, 1)),
                   c = row(octahedron.V, T(t, 2));
    EXPECT_GT(a.dot(b.cross(c)), 0.0) << t;  // counter-clockwise seen from outside
    EXPECT_NEAR(spherical_triangle_area(a, b, c), M_PI / 2, 1e-14) << t;
  }
  expect_oriented_surface(T, true);
}

TEST(SphericalDelaunay, IcosahedronGivesItsTwentyFaces) {
  const test::SphereMesh icosahedron = test::icosahedron();
  const Triangles T = spherical_delaunay(icosahedron.V);
  ASSERT_EQ(T.rows(), 20);
  EXPECT_EQ(triangle_sets(T), triangle_sets(icosahedron.F));
  for (Eigen::Index t = 0; t < T.rows(); ++t) {
    EXPECT_NEAR(spherical_triangle_area(row(icosahedron.V, T(t, 0)), row(icosahedron.V, T(t, 1)),
                                        row(icosahedron.V, T(t, 2))),
                4 * M_PI / 20, 1e-13)
        << t;
  }
  expect_oriented_surface(T, true);
}

TEST(SphericalDelaunay, RandomPointsAreEmptyCircleAndClosed) {
  std::mt19937_64 rng(7);
  for (const int n : {4, 5, 17, 60, 200}) {
    Vertices P(n, 3);
    for (int i = 0; i < n; ++i) P.row(i) = test::random_unit_vector(rng).transpose();
    const Triangles T = spherical_delaunay(P);
    EXPECT_EQ(T.rows(), 2 * n - 4) << n;  // Euler: a closed triangulation of the sphere
    expect_oriented_surface(T, true);
    expect_delaunay(P, T);
    double area = 0.0;
    for (Eigen::Index t = 0; t < T.rows(); ++t) {
      // A clockwise triangle (all points in one hemisphere) covers the far side.
      const double e = spherical_triangle_area(row(P, T(t, 0)), row(P, T(t, 1)), row(P, T(t, 2)));
      area += e > 0.0 ? e : 4 * M_PI + e;
    }
    EXPECT_NEAR(area, 4 * M_PI, 1e-9) << n;  // outward, no overlap, no gap
  }
}

TEST(SphericalDelaunay, PointsInOneHemisphereCloseTheHullClockwise) {
  std::mt19937_64 rng(11);
  Vertices P(40, 3);
  for (int i = 0; i < 40; ++i) {
    Vector3d v = test::random_unit_vector(rng);
    v.z() = 0.3 + 0.7 * std::abs(v.z());  // the cap z > 0.3
    P.row(i) = v.normalized().transpose();
  }
  const Triangles T = spherical_delaunay(P);
  EXPECT_EQ(T.rows(), 76);
  expect_oriented_surface(T, true);
  int clockwise = 0;
  for (Eigen::Index t = 0; t < T.rows(); ++t) {
    const SphericalCircle c =
        spherical_circumcircle(row(P, T(t, 0)), row(P, T(t, 1)), row(P, T(t, 2)));
    const bool is_cw = row(P, T(t, 0)).dot(row(P, T(t, 1)).cross(row(P, T(t, 2)))) < 0.0;
    EXPECT_EQ(is_cw, c.radius > M_PI / 2) << t;
    clockwise += is_cw;
  }
  EXPECT_GT(clockwise, 0);
  expect_delaunay(P, T);
}

TEST(SphericalDelaunay, RejectsDegenerateInput) {
  const test::SphereMesh octahedron = test::octahedron();
  Vertices coincident = octahedron.V;
  coincident.row(3) = coincident.row(0);
  EXPECT_THROW(spherical_delaunay(coincident), InvalidInputError);
  coincident.row(3) = (row(octahedron.V, 0) + Vector3d(0, 1e-12, 0)).normalized().transpose();
  EXPECT_THROW(spherical_delaunay(coincident), InvalidInputError);
  EXPECT_THROW(spherical_delaunay(octahedron.V.topRows(3)), InvalidInputError);  // too few
  Vertices equator(6, 3);  // all on one great circle
  for (int i = 0; i < 6; ++i) equator.row(i) << std::cos(i * 1.0), std::sin(i * 1.0), 0.0;
  EXPECT_THROW(spherical_delaunay(equator), InvalidInputError);
  Vertices not_unit = octahedron.V;
  not_unit.row(2) *= 2.0;
  EXPECT_THROW(spherical_delaunay(not_unit), InvalidInputError);
  not_unit.row(2).setConstant(std::nan(""));
  EXPECT_THROW(spherical_delaunay(not_unit), InvalidInputError);
  try {
    coincident.row(3) = coincident.row(0);
    spherical_delaunay(coincident);
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("points 0 and 3 coincide"), std::string::npos) << e.what();
  }
}

/// Points on the tangent plane at the north pole (x, y small), lifted to the sphere.
Vector3d lifted(double x, double y) { return Vector3d(x, y, 1.0).normalized(); }

TEST(AutomaticKeyMesh, PrunesTheBackAndTheTriangleAcrossTheMouth) {
  // A patch of markers around the north pole: a 5 by 5 grid, plus a small mouth in the
  // middle: corners R (left) and L, lips U above and D below, close together so that the
  // Delaunay triangulation joins U and D; the nose marker N sits to the right of the lips
  // (x = 0.03 and 0.05, between the lips and corner L), so the triangle U, D, N is Delaunay.
  std::vector<Vector3d> points;
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 5; ++j) {
      if (i == 2 && j == 2) continue;
      points.push_back(lifted(0.1 * (i - 2), 0.1 * (j - 2)));
    }
  }
  const int R = static_cast<int>(points.size());
  points.push_back(lifted(-0.06, 0.0));
  const int U = R + 1, D = R + 2, N = R + 3, L = R + 4;
  points.push_back(lifted(0.0, 0.012));
  points.push_back(lifted(0.0, -0.012));
  points.push_back(lifted(0.03, 0.0));
  points.push_back(lifted(0.07, 0.0));
  Vertices K(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t i = 0; i < points.size(); ++i) {
    K.row(static_cast<Eigen::Index>(i)) = points[i].transpose();
  }
  const std::set<std::set<int>> hull = triangle_sets(spherical_delaunay(K));
  ASSERT_TRUE(hull.count({U, D, N}));  // the set-up makes the triangle across the mouth
  ASSERT_TRUE(hull.count({U, D, R}));

  const MouthMarkers mouth{{U}, {D}, {R, L}};
  const Triangles T = automatic_key_mesh(K, mouth);
  const std::set<std::set<int>> kept = triangle_sets(T);
  EXPECT_FALSE(kept.count({U, D, N}));  // both lips and the nose: dropped
  EXPECT_TRUE(kept.count({U, D, R}));   // both lips and a corner: the masks split it
  // The back is gone: every triangle counter-clockwise, small, inside the patch.
  for (Eigen::Index t = 0; t < T.rows(); ++t) {
    const Vector3d a = row(K, T(t, 0)), b = row(K, T(t, 1)), c = row(K, T(t, 2));
    EXPECT_GT(spherical_triangle_area(a, b, c), 0.0) << t;
    EXPECT_LT(spherical_circumcircle(a, b, c).radius, 0.2) << t;
  }
  expect_oriented_surface(T, false);
  // The grid's 4 by 4 squares are covered: area of the hull of the grid less the hole.
  double area = 0.0;
  for (Eigen::Index t = 0; t < T.rows(); ++t) {
    area += spherical_triangle_area(row(K, T(t, 0)), row(K, T(t, 1)), row(K, T(t, 2)));
  }
  const double square =
      spherical_triangle_area(lifted(-0.2, -0.2), lifted(0.2, -0.2), lifted(0.2, 0.2)) +
      spherical_triangle_area(lifted(-0.2, -0.2), lifted(0.2, 0.2), lifted(-0.2, 0.2));
  EXPECT_LT(area, square);
  EXPECT_GT(area, 0.95 * square);
  EXPECT_NO_THROW(KeyMeshLocator(K, T));

  EXPECT_THROW(automatic_key_mesh(K, MouthMarkers{{U}, {D}, {R, 99}}), InvalidInputError);
  EXPECT_THROW(automatic_key_mesh(K.topRows(3), MouthMarkers{}), InvalidInputError);
}

/// target_a's skin on the sphere (the rig builder's steps 1–2 with the ICT options), and
/// the ict39 and animface41 layouts' key points on it.
class AutomaticKeyMeshOnTargetA : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    target_ = std::make_unique<PolygonMesh>(read_obj(test::ict_kit() / "identities/target_a.obj"));
    ict39_ =
        std::make_unique<MarkerLayout>(read_marker_layout(test::ict_kit() / "markers/ict39.json"));
    animface41_ = std::make_unique<MarkerLayout>(
        read_marker_layout(test::ict_kit() / "markers/animface41.json"));
    std::vector<int> marker_vertices;
    for (const LayoutMarker& m : ict39_->markers) marker_vertices.push_back(m.vertex);
    const RigBuildOptions options = ict_rig_build_options();
    surface_ = std::make_unique<PreparedSurface>(
        prepare_surface(*target_, marker_vertices, options.surface));
    sphere_ = std::make_unique<Vertices>(
        spherical_parameterization(surface_->V, surface_->F, options.sphere).sphere);
  }
  static void TearDownTestSuite() {
    target_.reset();
    ict39_.reset();
    animface41_.reset();
    surface_.reset();
    sphere_.reset();
  }
  static Vertices key_points(const MarkerLayout& layout) {
    Vertices K(static_cast<Eigen::Index>(layout.markers.size()), 3);
    for (std::size_t k = 0; k < layout.markers.size(); ++k) {
      const int s = surface_->surface_vertex[static_cast<std::size_t>(layout.markers[k].vertex)];
      EXPECT_GE(s, 0) << layout.markers[k].name;
      K.row(static_cast<Eigen::Index>(k)) = sphere_->row(s);
    }
    return K;
  }
  /// The fraction of the narrow face's skin vertices (0–6705) inside the key mesh.
  static double narrow_face_coverage(const Vertices& K, const Triangles& T) {
    const KeyMeshLocator locator(K, T);
    int inside = 0, total = 0;
    for (int v = 0; v <= 6705; ++v) {
      const int s = surface_->surface_vertex[static_cast<std::size_t>(v)];
      if (s < 0) continue;
      ++total;
      inside += locator.locate(sphere_->row(s).transpose()).has_value();
    }
    return static_cast<double>(inside) / total;
  }
  /// Checks what every automatic key mesh on a face must be, and prints its shape.
  static void expect_face_mesh(const MarkerLayout& layout, const Vertices& K, const Triangles& T) {
    ASSERT_NO_THROW(KeyMeshLocator(K, T));  // counter-clockwise, fold-free, no overlap
    expect_oriented_surface(T, false);
    // A disk: every marker used, Euler characteristic 1, one boundary loop.
    std::set<int> used;
    std::map<std::pair<int, int>, int> edges;
    for (Eigen::Index t = 0; t < T.rows(); ++t) {
      for (int j = 0; j < 3; ++j) {
        used.insert(T(t, j));
        const int a = T(t, j), b = T(t, (j + 1) % 3);
        ++edges[{std::min(a, b), std::max(a, b)}];
      }
    }
    EXPECT_EQ(used.size(), layout.markers.size());
    int boundary = 0;
    std::map<int, int> boundary_degree;
    for (const auto& [edge, uses] : edges) {
      if (uses != 1) continue;
      ++boundary;
      ++boundary_degree[edge.first];
      ++boundary_degree[edge.second];
    }
    const auto euler =
        static_cast<int>(used.size()) - static_cast<int>(edges.size()) + static_cast<int>(T.rows());
    EXPECT_EQ(euler, 1) << layout.name;
    for (const auto& [vertex, degree] : boundary_degree) {
      EXPECT_EQ(degree, 2) << layout.markers[static_cast<std::size_t>(vertex)].name;
    }
    // The mouth: the lip contour (each lip from corner to corner, sorted along the line
    // between the corners) is in the mesh, and no triangle joins both lips through a
    // marker off the mouth.
    const std::vector<int> upper = layout.indices(layout.upper_lip);
    const std::vector<int> lower = layout.indices(layout.lower_lip);
    const int right = layout.marker_index(layout.mouth_corners[0]);
    const int left = layout.marker_index(layout.mouth_corners[1]);
    const Vector3d across = row(K, left) - row(K, right);
    for (std::vector<int> lip : {upper, lower}) {
      std::sort(lip.begin(), lip.end(),
                [&](int a, int b) { return row(K, a).dot(across) < row(K, b).dot(across); });
      lip.insert(lip.begin(), right);
      lip.push_back(left);
      for (std::size_t i = 0; i + 1 < lip.size(); ++i) {
        EXPECT_TRUE(edges.count({std::min(lip[i], lip[i + 1]), std::max(lip[i], lip[i + 1])}))
            << layout.markers[static_cast<std::size_t>(lip[i])].name << " - "
            << layout.markers[static_cast<std::size_t>(lip[i + 1])].name;
      }
    }
    const std::set<int> upper_set(upper.begin(), upper.end()),
        lower_set(lower.begin(), lower.end());
    int mouth_triangles = 0;
    for (Eigen::Index t = 0; t < T.rows(); ++t) {
      bool has_upper = false, has_lower = false, off_mouth = false;
      for (int j = 0; j < 3; ++j) {
        const int k = T(t, j);
        has_upper = has_upper || upper_set.count(k);
        has_lower = has_lower || lower_set.count(k);
        off_mouth =
            off_mouth || (!upper_set.count(k) && !lower_set.count(k) && k != left && k != right);
      }
      EXPECT_FALSE(has_upper && has_lower && off_mouth) << "triangle " << t;
      mouth_triangles += has_upper && has_lower;
    }
    std::cout << layout.name << ": " << T.rows() << " triangles, " << boundary
              << " boundary edges, " << mouth_triangles
              << " triangles between the lips (lip markers and corners only)\n";
  }

  static std::unique_ptr<PolygonMesh> target_;
  static std::unique_ptr<MarkerLayout> ict39_;
  static std::unique_ptr<MarkerLayout> animface41_;
  static std::unique_ptr<PreparedSurface> surface_;
  static std::unique_ptr<Vertices> sphere_;
};
std::unique_ptr<PolygonMesh> AutomaticKeyMeshOnTargetA::target_;
std::unique_ptr<MarkerLayout> AutomaticKeyMeshOnTargetA::ict39_;
std::unique_ptr<MarkerLayout> AutomaticKeyMeshOnTargetA::animface41_;
std::unique_ptr<PreparedSurface> AutomaticKeyMeshOnTargetA::surface_;
std::unique_ptr<Vertices> AutomaticKeyMeshOnTargetA::sphere_;

TEST_F(AutomaticKeyMeshOnTargetA, Ict39CoversTheFaceAndMeetsTheHandMadeMesh) {
  const Vertices K = key_points(*ict39_);
  const Triangles T = automatic_key_mesh(K, *ict39_);
  expect_face_mesh(*ict39_, K, T);

  Triangles hand(static_cast<Eigen::Index>(ict39_->key_triangles.size()), 3);
  const auto indices = ict39_->key_triangle_indices();
  for (std::size_t t = 0; t < indices.size(); ++t) {
    for (int j = 0; j < 3; ++j) hand(static_cast<Eigen::Index>(t), j) = indices[t][j];
  }
  const std::set<std::set<int>> automatic = triangle_sets(T), hand_made = triangle_sets(hand);
  int agree = 0;
  for (const auto& t : hand_made) agree += automatic.count(t);
  const double coverage = narrow_face_coverage(K, T), hand_coverage = narrow_face_coverage(K, hand);
  std::cout << "ict39 on target_a: " << T.rows() << " automatic triangles, " << agree << " of the "
            << hand.rows() << " hand-made ones among them; narrow face inside the key mesh "
            << coverage << " (hand-made " << hand_coverage << ")\n";
  EXPECT_GE(agree, 30);
  EXPECT_GE(coverage, hand_coverage);  // the hand-made mesh leaves the eyes open
  EXPECT_GT(coverage, 0.8);
}

TEST_F(AutomaticKeyMeshOnTargetA, Animface41CoversTheFace) {
  const Vertices K = key_points(*animface41_);
  const Triangles T = automatic_key_mesh(K, *animface41_);
  expect_face_mesh(*animface41_, K, T);
  const double coverage = narrow_face_coverage(K, T);
  std::cout << "animface41 on target_a: " << T.rows()
            << " automatic triangles; narrow face inside the key mesh " << coverage << "\n";
  EXPECT_GT(coverage, 0.75);
  const std::vector<std::array<std::string, 3>> names = key_triangle_names(*animface41_, T);
  ASSERT_EQ(names.size(), static_cast<std::size_t>(T.rows()));
  EXPECT_EQ(names[0][0], animface41_->markers[static_cast<std::size_t>(T(0, 0))].name);
  EXPECT_THROW(automatic_key_mesh(K.topRows(40), *animface41_), InvalidInputError);
}

// The whole rig path with the automatic key mesh written into the layout, as build_weights
// would use it, against the hand-made key mesh on the same frames.
TEST_F(AutomaticKeyMeshOnTargetA, Ict39RigScoresLikeTheHandMadeMeshOnAlexRom3JawOpen) {
  MarkerLayout automatic = *ict39_;
  automatic.key_triangles =
      key_triangle_names(*ict39_, automatic_key_mesh(key_points(*ict39_), *ict39_));
  const RigBuildOptions options = ict_rig_build_options();
  const BuildResult hand = build_weights(*target_, *ict39_, options);
  const BuildResult made = build_weights(*target_, automatic, options);
  EXPECT_EQ(made.folded, 0);
  const FaceModel model(test::ict_kit());
  const Vertices actor = read_obj_vertices(test::ict_kit() / "identities/actor.obj");
  const Take take = read_live_link_csv(test::data_path("takes/arkit/alex_rom_3.csv"));
  const std::vector<LinearMap> maps = {{"hand_made", Eigen::MatrixXd(hand.W)},
                                       {"automatic", Eigen::MatrixXd(made.W)}};
  EvaluationOptions evaluation;  // 300 frames around the take's widest jawOpen (2273)
  evaluation.first_frame = 2100;
  evaluation.frame_count = 300;
  const std::vector<Accuracy> results =
      evaluate_linear_maps(model, *ict39_, actor, target_->V, take, maps, evaluation);
  for (const Accuracy& a : results) std::cout << a.to_json() << "\n";
  std::cout << "mask fallbacks: hand-made " << hand.mask_fallbacks << ", automatic "
            << made.mask_fallbacks << "\n";
  ASSERT_EQ(results.size(), 2u);
  EXPECT_GT(results[1].frames, 250u);
  EXPECT_LT(results[1].rel_rms_narrow, 1.1 * results[0].rel_rms_narrow);
  EXPECT_LT(results[1].lip_gap_p95_mm, results[0].lip_gap_p95_mm + 1.0);
}

}  // namespace
}  // namespace facerelay
