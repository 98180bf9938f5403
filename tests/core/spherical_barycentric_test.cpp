#include "core/spherical_barycentric.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <iostream>
#include <numbers>
#include <random>

#include "core/errors.h"
#include "spherical_meshes.h"

namespace facerelay {
namespace {

using Eigen::Vector3d;
using test::SphereMesh;

Vector3d corner(const SphereMesh& mesh, int f, int k) { return mesh.V.row(mesh.F(f, k)); }

// How many triangles of `mesh` contain p by the robust test, and the last of them.
int containing_count(const SphereMesh& mesh, const Vector3d& p, int* which = nullptr) {
  int count = 0;
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    const int t = static_cast<int>(f);
    if (spherical_triangle_contains(corner(mesh, t, 0), corner(mesh, t, 1), corner(mesh, t, 2),
                                    p)) {
      ++count;
      if (which) *which = t;
    }
  }
  return count;
}

// A point on the sphere at latitude `lat` and longitude `lon`.
Vector3d spherical_point(double lat, double lon) {
  return {std::cos(lat) * std::cos(lon), std::cos(lat) * std::sin(lon), std::sin(lat)};
}

TEST(SphericalTriangleArea, OctantIsHalfPi) {
  EXPECT_NEAR(spherical_triangle_area(Vector3d::UnitX(), Vector3d::UnitY(), Vector3d::UnitZ()),
              std::numbers::pi / 2, 1e-15);
}

TEST(SphericalTriangleArea, OctahedronAndIcosphereCoverTheSphere) {
  for (const SphereMesh& mesh : {test::octahedron(), test::subdivided(test::icosahedron(), 2)}) {
    double total = 0.0;
    for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
      const int t = static_cast<int>(f);
      total += spherical_triangle_area(corner(mesh, t, 0), corner(mesh, t, 1), corner(mesh, t, 2));
    }
    EXPECT_NEAR(total, 4 * std::numbers::pi, 1e-12);
  }
}

TEST(SphericalTriangleArea, FlippedOrientationNegatesTheArea) {
  std::mt19937_64 rng(7);
  for (int k = 0; k < 100; ++k) {
    const Vector3d a = test::random_unit_vector(rng), b = test::random_unit_vector(rng),
                   c = test::random_unit_vector(rng);
    const double area = spherical_triangle_area(a, b, c);
    EXPECT_NEAR(spherical_triangle_area(a, c, b), -area, 1e-14);
    EXPECT_NEAR(spherical_triangle_area(b, c, a), area, 1e-14);  // cyclic: same triangle
  }
  EXPECT_LT(spherical_triangle_area(Vector3d::UnitX(), Vector3d::UnitZ(), Vector3d::UnitY()), 0);
}

// A right isosceles triangle at the north pole with legs h: tan(E / 2) = tan²(h / 2).
TEST(SphericalTriangleArea, TinyTriangleMatchesAnalyticAndPlanarArea) {
  const double h = 1e-4;
  const Vector3d a = Vector3d::UnitZ();
  const Vector3d b{std::sin(h), 0.0, std::cos(h)};
  const Vector3d c{0.0, std::sin(h), std::cos(h)};
  const double analytic = 2.0 * std::atan(std::pow(std::tan(h / 2), 2));
  const double planar = 0.5 * (b - a).cross(c - a).norm();
  const double area = spherical_triangle_area(a, b, c);
  // The plain triple product of the same inputs, for the record.
  const double plain = 2.0 * std::atan2(a.dot(b.cross(c)), 1.0 + a.dot(b) + b.dot(c) + c.dot(a));
  std::cout << "tiny triangle (h = 1e-4): relative error difference form "
            << std::abs(area - analytic) / analytic << ", plain triple product "
            << std::abs(plain - analytic) / analytic << ", planar vs spherical "
            << std::abs(planar - analytic) / analytic << "\n";
  EXPECT_NEAR(area, analytic, 1e-10 * analytic);
  EXPECT_NEAR(area, planar, 1e-8 * planar);

  // Rotated anywhere (inputs rounded again): still the planar area to 1e-8, and the stored
  // inputs' area in long double to ~1e-15, where the plain triple product loses digits.
  std::mt19937_64 rng(11);
  double worst_difference_form = 0.0, worst_plain = 0.0;
  for (int k = 0; k < 50; ++k) {
    const Eigen::Matrix3d R =
        Eigen::Quaterniond(
            Eigen::Vector4d(test::random_unit_vector(rng).homogeneous().normalized()))
            .toRotationMatrix();
    const Vector3d ra = (R * a).normalized(), rb = (R * b).normalized(), rc = (R * c).normalized();
    const double rotated_planar = 0.5 * (rb - ra).cross(rc - ra).norm();
    const double rotated = spherical_triangle_area(ra, rb, rc);
    EXPECT_NEAR(rotated, rotated_planar, 1e-8 * rotated_planar);
    const Eigen::Matrix<long double, 3, 1> la = ra.cast<long double>(), lb = rb.cast<long double>(),
                                           lc = rc.cast<long double>();
    const long double reference =
        2 * std::atan2(la.dot((lb - la).cross(lc - la)), 1 + la.dot(lb) + lb.dot(lc) + lc.dot(la));
    const double rotated_plain =
        2.0 * std::atan2(ra.dot(rb.cross(rc)), 1.0 + ra.dot(rb) + rb.dot(rc) + rc.dot(ra));
    worst_difference_form = std::max(
        worst_difference_form, static_cast<double>(std::abs(rotated - reference) / reference));
    worst_plain =
        std::max(worst_plain, static_cast<double>(std::abs(rotated_plain - reference) / reference));
  }
  std::cout << "tiny triangles rotated: worst relative error difference form "
            << worst_difference_form << ", plain triple product " << worst_plain << "\n";
  EXPECT_LT(worst_difference_form, 1e-13);
}

// An isosceles needle: base L on the equator, apex at latitude w over its midpoint. Two right
// triangles with legs L/2 and w: tan(E / 4) = tan(L / 4) tan(w / 2).
TEST(SphericalTriangleArea, ThinTriangleMatchesAnalyticArea) {
  const double L = 1.0, w = 1e-6;
  const Vector3d a = spherical_point(0.0, 0.0), b = spherical_point(0.0, L);
  const Vector3d c = spherical_point(w, L / 2);
  const double analytic = 4.0 * std::atan(std::tan(L / 4) * std::tan(w / 2));
  const double area = spherical_triangle_area(a, b, c);
  std::cout << "thin triangle (1 rad by 1e-6 rad): relative error "
            << std::abs(area - analytic) / analytic << "\n";
  EXPECT_NEAR(area, analytic, 1e-9 * analytic);
  EXPECT_NEAR(spherical_triangle_area(b, c, a), analytic, 1e-9 * analytic);
  EXPECT_NEAR(spherical_triangle_area(c, a, b), analytic, 1e-9 * analytic);
}

TEST(SphericalBarycentric, CornersGetExactUnitCoordinates) {
  std::mt19937_64 rng(3);
  for (int k = 0; k < 20; ++k) {
    Vector3d a = test::random_unit_vector(rng), b = test::random_unit_vector(rng),
             c = test::random_unit_vector(rng);
    if (spherical_triangle_area(a, b, c) < 0) std::swap(b, c);
    EXPECT_EQ(spherical_barycentric(a, a, b, c), Vector3d(1, 0, 0));
    EXPECT_EQ(spherical_barycentric(b, a, b, c), Vector3d(0, 1, 0));
    EXPECT_EQ(spherical_barycentric(c, a, b, c), Vector3d(0, 0, 1));
  }
}

TEST(SphericalBarycentric, EdgeMidpoint) {
  // c as far from a as from b: the arc midpoint of a, b gets c_a = c_b = 1/2, c_c = 0.
  const Vector3d a = spherical_point(0.0, -0.3), b = spherical_point(0.0, 0.3);
  const Vector3d c = spherical_point(0.4, 0.0);
  const Vector3d m = (a + b).normalized();
  const Vector3d coordinates = spherical_barycentric(m, a, b, c);
  EXPECT_NEAR(coordinates[0], 0.5, 1e-15);
  EXPECT_NEAR(coordinates[1], 0.5, 1e-15);
  EXPECT_NEAR(coordinates[2], 0.0, 1e-15);

  // A scalene triangle: c_c is still 0 and c_a + c_b = 1, but on the sphere the median does
  // not halve the area, so the midpoint's coordinates differ (unlike in the plane).
  const Vector3d near_a = spherical_point(0.5, -0.25);
  const Vector3d scalene = spherical_barycentric(m, a, b, near_a);
  EXPECT_NEAR(scalene[2], 0.0, 1e-15);
  EXPECT_NEAR(scalene[0] + scalene[1], 1.0, 1e-15);
  EXPECT_GT(std::abs(scalene[0] - scalene[1]), 1e-3);
}

TEST(SphericalBarycentric, CentroidOfEquilateralGetsThirds) {
  const SphereMesh ico = test::icosahedron();
  for (int f = 0; f < 20; ++f) {
    const Vector3d a = corner(ico, f, 0), b = corner(ico, f, 1), c = corner(ico, f, 2);
    const Vector3d coordinates = spherical_barycentric((a + b + c).normalized(), a, b, c);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(coordinates[k], 1.0 / 3, 1e-15);
  }
}

TEST(SphericalBarycentric, DegenerateTriangleThrows) {
  const Vector3d a = Vector3d::UnitX();
  EXPECT_THROW(spherical_barycentric(Vector3d::UnitY(), a, a, a), InvalidInputError);
}

TEST(SphericalOrientation, ReversedArcGivesTheOppositeSideExactly) {
  std::mt19937_64 rng(5);
  for (int k = 0; k < 2000; ++k) {
    const Vector3d a = test::random_unit_vector(rng), b = test::random_unit_vector(rng);
    // Points on (or within rounding of) the great circle, and its endpoints.
    const double t = std::uniform_real_distribution<double>(-0.5, 1.5)(rng);
    for (const Vector3d& p : {((1 - t) * a + t * b).normalized(), a, b}) {
      const int side = spherical_orientation(a, b, p);
      ASSERT_NE(side, 0);
      EXPECT_EQ(spherical_orientation(b, a, p), -side);
    }
  }
  EXPECT_EQ(spherical_orientation(Vector3d::UnitX(), Vector3d::UnitY(), Vector3d::UnitZ()), 1);
  EXPECT_EQ(spherical_orientation(Vector3d::UnitX(), Vector3d::UnitX(), Vector3d::UnitZ()), 0);
}

TEST(SphericalTriangleContains, RandomPointsFallInExactlyOneIcosahedronTriangle) {
  const SphereMesh ico = test::icosahedron();
  std::mt19937_64 rng(17);
  for (int k = 0; k < 10000; ++k) {
    const Vector3d p = test::random_unit_vector(rng);
    int t = -1;
    ASSERT_EQ(containing_count(ico, p, &t), 1) << "point " << p.transpose();
    const Vector3d coordinates =
        spherical_barycentric(p, corner(ico, t, 0), corner(ico, t, 1), corner(ico, t, 2));
    EXPECT_GE(coordinates.minCoeff(), -1e-12);
    EXPECT_NEAR(coordinates.sum(), 1.0, 1e-12);
  }
}

TEST(SphericalTriangleContains, PointsOnEdgesAndVerticesFallInExactlyOneTriangle) {
  // Octahedron: its edges lie in coordinate planes, so these points are exactly on them and
  // every determinant of the test is an exact zero: the perturbation decides alone.
  const SphereMesh octa = test::octahedron();
  for (Eigen::Index v = 0; v < octa.V.rows(); ++v) {
    EXPECT_EQ(containing_count(octa, octa.V.row(v)), 1) << "vertex " << v;
  }
  for (int k = 0; k < 64; ++k) {
    const double t = 2 * std::numbers::pi * k / 64;
    const Vector3d on_equator{std::cos(t), std::sin(t), 0.0};
    for (const Vector3d& p : {on_equator, Vector3d(on_equator.z(), on_equator.x(), on_equator.y()),
                              Vector3d(on_equator.y(), on_equator.z(), on_equator.x())}) {
      EXPECT_EQ(containing_count(octa, p), 1) << "edge point " << p.transpose();
    }
  }
  // Icosahedron and a subdivided one: vertices, and points on edges up to rounding.
  for (const SphereMesh& mesh : {test::icosahedron(), test::subdivided(test::icosahedron(), 2)}) {
    for (Eigen::Index v = 0; v < mesh.V.rows(); ++v) {
      EXPECT_EQ(containing_count(mesh, mesh.V.row(v)), 1) << "vertex " << v;
    }
    for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
      for (int k = 0; k < 3; ++k) {
        const Vector3d a = corner(mesh, static_cast<int>(f), k);
        const Vector3d b = corner(mesh, static_cast<int>(f), (k + 1) % 3);
        for (double s : {0.5, 0.25, 1e-9}) {
          EXPECT_EQ(containing_count(mesh, ((1 - s) * a + s * b).normalized()), 1);
        }
      }
    }
  }
}

class KeyMeshLocatorTest : public ::testing::Test {
 protected:
  // A 60-triangle partial key mesh: a cap of a 320-triangle icosphere.
  static SphereMesh cap_mesh() {
    return test::cap(test::subdivided(test::icosahedron(), 2), Vector3d(0.3, -0.5, 0.8), 60);
  }
};

TEST_F(KeyMeshLocatorTest, AgreesWithBruteForceOnAPartialMesh) {
  const SphereMesh key = cap_mesh();
  const KeyMeshLocator locator(key.V, key.F);
  ASSERT_FALSE(locator.boundary_edges().empty());
  std::mt19937_64 rng(23);
  int inside = 0;
  for (int k = 0; k < 10000; ++k) {
    // Half the points near the cap, half anywhere.
    Vector3d p = test::random_unit_vector(rng);
    if (k % 2 == 0) p = (p + 2.5 * Vector3d(0.3, -0.5, 0.8).normalized()).normalized();
    int expected = -1;
    const int count = containing_count(key, p, &expected);
    ASSERT_LE(count, 1) << "point " << p.transpose();
    const auto location = locator.locate(p);
    ASSERT_EQ(location.has_value(), count == 1) << "point " << p.transpose();
    if (!location) continue;
    ++inside;
    EXPECT_EQ(location->triangle, expected);
    EXPECT_GE(location->barycentric.minCoeff(), 0.0);
    EXPECT_NEAR(location->barycentric.sum(), 1.0, 1e-12);
    const Vector3d direct = spherical_barycentric(
        p, corner(key, expected, 0), corner(key, expected, 1), corner(key, expected, 2));
    EXPECT_LT((location->barycentric - direct).cwiseAbs().maxCoeff(), 1e-12);
  }
  std::cout << inside << " of 10000 points inside the 60-triangle cap\n";
  EXPECT_GT(inside, 1000);
}

TEST_F(KeyMeshLocatorTest, EveryPointOfAClosedMeshIsLocated) {
  const SphereMesh mesh = test::subdivided(test::icosahedron(), 1);
  const KeyMeshLocator locator(mesh.V, mesh.F);
  EXPECT_TRUE(locator.boundary_edges().empty());
  EXPECT_FALSE(locator.nearest_feature(Vector3d::UnitX()).has_value());
  std::mt19937_64 rng(29);
  for (int k = 0; k < 5000; ++k) {
    const Vector3d p = test::random_unit_vector(rng);
    const auto location = locator.locate(p);
    ASSERT_TRUE(location.has_value()) << "point " << p.transpose();
    EXPECT_GE(location->barycentric.minCoeff(), 0.0);
    EXPECT_NEAR(location->barycentric.sum(), 1.0, 1e-12);
  }
  for (Eigen::Index v = 0; v < mesh.V.rows(); ++v) {
    const auto location = locator.locate(mesh.V.row(v));
    ASSERT_TRUE(location.has_value());
    EXPECT_EQ(location->barycentric.maxCoeff(), 1.0);  // a corner: exactly one
  }
}

TEST_F(KeyMeshLocatorTest, TestsFarFewerTrianglesThanAll) {
  const SphereMesh mesh = test::subdivided(test::icosahedron(), 3);  // 1280 triangles
  const KeyMeshLocator locator(mesh.V, mesh.F);
  std::mt19937_64 rng(31);
  std::size_t most = 0, total = 0;
  for (int k = 0; k < 2000; ++k) {
    const std::size_t n = locator.candidates(test::random_unit_vector(rng)).size();
    most = std::max(most, n);
    total += n;
  }
  std::cout << "grid " << locator.grid_resolution() << ": at most " << most << ", mean "
            << static_cast<double>(total) / 2000 << " of 1280 triangles tested per point\n";
  EXPECT_LT(most, 1280u / 20);
}

TEST_F(KeyMeshLocatorTest, NearestFeatureMatchesDenseSamplingOfTheBoundary) {
  const SphereMesh key = cap_mesh();
  const KeyMeshLocator locator(key.V, key.F);
  std::mt19937_64 rng(37);
  int edges = 0, corners = 0;
  for (int k = 0; k < 300; ++k) {
    const Vector3d p = test::random_unit_vector(rng);
    const auto feature = locator.nearest_feature(p);
    ASSERT_TRUE(feature.has_value());
    // The feature's distance is the distance to its nearest point.
    EXPECT_NEAR(feature->distance, angular_distance(p, feature->nearest), 1e-12);
    // Nothing on the boundary is nearer; dense samples come within one step of it.
    double sampled = 10.0;
    const int steps = 400;
    for (const auto& [ia, ib, t] : locator.boundary_edges()) {
      const Vector3d a = key.V.row(ia), b = key.V.row(ib);
      const double angle = angular_distance(a, b);
      for (int s = 0; s <= steps; ++s) {
        const double u = angle * s / steps;
        const Vector3d q = (std::sin(angle - u) * a + std::sin(u) * b) / std::sin(angle);
        sampled = std::min(sampled, angular_distance(p, q));
      }
    }
    EXPECT_LE(feature->distance, sampled + 1e-12);
    EXPECT_GE(feature->distance, sampled - 0.5 * locator.mean_edge_angle() / steps - 1e-12);
    EXPECT_NEAR(feature->weights[0] + feature->weights[1], 1.0, 1e-12);
    (feature->is_corner() ? corners : edges)++;
  }
  EXPECT_GT(edges, 0);
  EXPECT_GT(corners, 0);
}

TEST_F(KeyMeshLocatorTest, EdgeFeatureWeightsContinueTheInsideCoordinates) {
  const SphereMesh key = cap_mesh();
  const KeyMeshLocator locator(key.V, key.F);
  for (const auto& [ia, ib, t] : locator.boundary_edges()) {
    const Vector3d a = key.V.row(ia), b = key.V.row(ib);
    const Vector3d on_edge = (0.7 * a + 0.3 * b).normalized();
    const Vector3d outward = -a.cross(b).normalized();  // the mesh lies left of a→b
    const auto feature = locator.nearest_feature((on_edge + 1e-9 * outward).normalized());
    const auto location = locator.locate((on_edge - 1e-9 * outward).normalized());
    ASSERT_TRUE(feature && location);
    ASSERT_FALSE(feature->is_corner());
    EXPECT_EQ(location->triangle, t);
    for (int k = 0; k < 3; ++k) {
      const int key_index = key.F(t, k);
      const double inside = location->barycentric[k];
      const double outside = key_index == ia   ? feature->weights[0]
                             : key_index == ib ? feature->weights[1]
                                               : 0.0;
      EXPECT_NEAR(inside, outside, 1e-7);
    }
  }
}

TEST(KeyMeshLocator, RejectsBrokenKeyMeshes) {
  SphereMesh octa = test::octahedron();
  {
    Triangles F = octa.F;
    std::swap(F(2, 1), F(2, 2));  // clockwise
    EXPECT_THROW(KeyMeshLocator(octa.V, F), InvalidInputError);
  }
  {
    Triangles F = octa.F;
    F(0, 0) = 6;  // out of range
    EXPECT_THROW(KeyMeshLocator(octa.V, F), InvalidInputError);
  }
  {
    Triangles F(2, 3);
    F.row(0) = octa.F.row(0);
    F.row(1) = octa.F.row(0);  // the same triangle twice
    EXPECT_THROW(KeyMeshLocator(octa.V, F), InvalidInputError);
  }
  {
    Vertices V = octa.V;
    V.row(3) *= 2.0;  // not on the unit sphere
    EXPECT_THROW(KeyMeshLocator(V, octa.F), InvalidInputError);
  }
  EXPECT_NO_THROW(KeyMeshLocator(octa.V, octa.F));
}

}  // namespace
}  // namespace facerelay
