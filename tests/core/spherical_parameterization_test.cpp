#include "core/spherical_parameterization.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <map>
#include <tuple>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "core/errors.h"
#include "core/mesh_topology.h"
#include "core/obj.h"
#include "core/surface_preparation.h"
#include "test_data.h"
#include "test_meshes.h"

namespace facerelay {
namespace {

using test::subdivided_cube;
using test::TriangleMesh;

// Splits every triangle into four at its edge midpoints (moved onto the unit sphere
// when `onto_sphere`).
TriangleMesh midpoint_subdivision(const TriangleMesh& mesh, bool onto_sphere) {
  std::map<std::pair<int, int>, int> midpoint;
  std::vector<Eigen::RowVector3d> points;
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) points.push_back(mesh.V.row(i));
  auto middle = [&](int a, int b) {
    auto key = std::minmax(a, b);
    auto it = midpoint.find(key);
    if (it != midpoint.end()) return it->second;
    Eigen::RowVector3d p = (points[a] + points[b]) / 2.0;
    if (onto_sphere) p.normalize();
    points.push_back(p);
    return midpoint[key] = static_cast<int>(points.size()) - 1;
  };
  TriangleMesh result;
  result.F.resize(4 * mesh.F.rows(), 3);
  for (Eigen::Index t = 0; t < mesh.F.rows(); ++t) {
    const int a = mesh.F(t, 0), b = mesh.F(t, 1), c = mesh.F(t, 2);
    const int ab = middle(a, b), bc = middle(b, c), ca = middle(c, a);
    result.F.row(4 * t) << a, ab, ca;
    result.F.row(4 * t + 1) << ab, b, bc;
    result.F.row(4 * t + 2) << ca, bc, c;
    result.F.row(4 * t + 3) << ab, bc, ca;
  }
  result.V.resize(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t i = 0; i < points.size(); ++i) result.V.row(static_cast<Eigen::Index>(i)) = points[i];
  return result;
}

// The regular icosahedron on the unit sphere, subdivided `levels` times.
TriangleMesh icosphere(int levels) {
  const double phi = (1.0 + std::sqrt(5.0)) / 2.0;
  TriangleMesh mesh;
  mesh.V.resize(12, 3);
  mesh.V << -1, phi, 0, 1, phi, 0, -1, -phi, 0, 1, -phi, 0, 0, -1, phi, 0, 1, phi, 0, -1, -phi, 0, 1,
      -phi, phi, 0, -1, phi, 0, 1, -phi, 0, -1, -phi, 0, 1;
  mesh.V.rowwise().normalize();
  mesh.F.resize(20, 3);
  mesh.F << 0, 11, 5, 0, 5, 1, 0, 1, 7, 0, 7, 10, 0, 10, 11, 1, 5, 9, 5, 11, 4, 11, 10, 2, 10, 7, 6, 7, 1,
      8, 3, 9, 4, 3, 4, 2, 3, 2, 6, 3, 6, 8, 3, 8, 9, 4, 9, 5, 2, 4, 11, 6, 2, 10, 8, 6, 7, 9, 8, 1;
  for (int level = 0; level < levels; ++level) mesh = midpoint_subdivision(mesh, true);
  return mesh;
}


// The icosphere of `levels` with a smooth pit pressed into its north pole, its floor
// `depth` below the pole: from depth 1 on the floor lies below the bounding-box centre,
// the mesh is not star-shaped and the initial projection folds.
TriangleMesh pitted_sphere(int levels, double depth) {
  TriangleMesh mesh = icosphere(levels);
  const Eigen::RowVector3d pole(0, 0, 1);
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) {
    const double squared = (mesh.V.row(i) - pole).squaredNorm();
    mesh.V(i, 2) -= depth * std::exp(-squared / 0.25);
  }
  return mesh;
}

// The rotation R minimizing Σ |R a_i − b_i|² (Kabsch), for results defined up to a rotation.
Eigen::Matrix3d best_rotation(const Vertices& A, const Vertices& B) {
  const Eigen::Matrix3d H = A.transpose() * B;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() > 0 ? 1.0 : -1.0;
  return svd.matrixV() * D * svd.matrixU().transpose();
}

double signed_volume(const Vertices& V, const Triangles& F) {
  double volume = 0;
  for (Eigen::Index t = 0; t < F.rows(); ++t) {
    Eigen::Vector3d a = V.row(F(t, 0)), b = V.row(F(t, 1)), c = V.row(F(t, 2));
    volume += a.dot(b.cross(c)) / 6;
  }
  return volume;
}

void expect_unit_rows(const Vertices& P) {
  for (Eigen::Index i = 0; i < P.rows(); ++i) ASSERT_NEAR(P.row(i).norm(), 1.0, 1e-12) << i;
}

TEST(SphericalParameterization, FoldedTriangleCount) {
  TriangleMesh ico = icosphere(0);
  EXPECT_EQ(folded_triangle_count(ico.V, ico.F), 0);
  Triangles flipped = ico.F;
  std::swap(flipped(3, 1), flipped(3, 2));
  std::swap(flipped(7, 1), flipped(7, 2));
  EXPECT_EQ(folded_triangle_count(ico.V, flipped), 2);
  Vertices collapsed = ico.V;
  collapsed.rowwise() = ico.V.row(0);
  EXPECT_EQ(folded_triangle_count(collapsed, ico.F), 20);  // det = 0 counts as folded
}

TEST(SphericalParameterization, SymmetricIcospheresMapOntoThemselves) {
  // The icosahedron and its first subdivision: every vertex is fixed by a rotation of the
  // icosahedral group, so the sphere positions are a fixed point of eq. (1)–(2). Scaled
  // and moved, the mesh must come back to them, up to a rotation that here is identity
  // (the projection starts at them and every step is equivariant).
  for (int levels : {0, 1}) {
    TriangleMesh ico = icosphere(levels);
    Vertices V = (ico.V * 3.0).rowwise() + Eigen::RowVector3d(1, -2, 5);
    SphericalParameterization p = spherical_parameterization(V, ico.F);
    EXPECT_EQ(p.folded, 0);
    EXPECT_LT(p.residual, 1e-9);
    EXPECT_LT((p.sphere - ico.V).cwiseAbs().maxCoeff(), 1e-9) << "levels " << levels;
  }
}

TEST(SphericalParameterization, SubdividedIcosphereStaysCloseAndFoldFree) {
  // From level 2 on, vertices on mirror planes only are free to slide along them, so the
  // fixed point moves slightly off the input; it stays fold-free, centred, and rotating
  // the input rotates the output.
  TriangleMesh ico = icosphere(3);
  SphericalParameterization p = spherical_parameterization(ico.V, ico.F);
  expect_unit_rows(p.sphere);
  EXPECT_EQ(p.folded, 0);
  EXPECT_EQ(folded_triangle_count(p.sphere, ico.F), 0);
  EXPECT_LT(p.residual, 1e-9);
  const double deviation = (p.sphere - ico.V).rowwise().norm().maxCoeff();
  std::cout << "icosphere(3): " << ico.V.rows() << " vertices, " << p.sweeps
            << " iterations, max deviation from the input " << deviation << "\n";
  EXPECT_LT(deviation, 0.05);  // an edge is about 0.16 long

  const Eigen::Matrix3d rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  Vertices rotated = ico.V * rotation.transpose();
  SphericalParameterization q = spherical_parameterization(rotated, ico.F);
  EXPECT_LT((q.sphere - p.sphere * rotation.transpose()).cwiseAbs().maxCoeff(), 1e-7);
}

TEST(SphericalParameterization, GaussSeidelReachesTheSameFixedPoint) {
  TriangleMesh ico = icosphere(2);
  SphericalParameterizationOptions options;
  options.solver = SphericalSolver::gauss_seidel;
  options.relaxation = 1.5;
  SphericalParameterization gs = spherical_parameterization(ico.V, ico.F, options);
  SphericalParameterization pc = spherical_parameterization(ico.V, ico.F);
  EXPECT_EQ(gs.folded, 0);
  std::cout << "icosphere(2): Gauss-Seidel (omega 1.5) " << gs.sweeps << " sweeps, preconditioned "
            << pc.sweeps << " iterations\n";
  // The fixed point is unique up to a rotation, and the two solvers turn differently.
  const Eigen::Matrix3d R = best_rotation(gs.sphere, pc.sphere);
  EXPECT_LT((gs.sphere * R.transpose() - pc.sphere).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(SphericalParameterization, SubdividedCubeBecomesFoldFree) {
  TriangleMesh cube = subdivided_cube(12);
  SphericalParameterization p = spherical_parameterization(cube.V, cube.F);
  expect_unit_rows(p.sphere);
  EXPECT_EQ(folded_triangle_count(p.sphere, cube.F), 0);
  EXPECT_LT(p.residual, 1e-9);
}

TEST(SphericalParameterization, PittedSphereUnfolds) {
  // Depth 1.2: the pit floor (z = −0.2) lies below the bounding-box centre. (From depth
  // 1.5 on the fixed point itself folds: about 1,700 of 5,120 triangles.)
  TriangleMesh pitted = pitted_sphere(4, 1.2);
  ASSERT_GT(signed_volume(pitted.V, pitted.F), 0.0);
  const Eigen::RowVector3d centre = (pitted.V.colwise().minCoeff() + pitted.V.colwise().maxCoeff()) / 2;
  Vertices projected = pitted.V.rowwise() - centre;
  projected.rowwise().normalize();
  const int initially_folded = folded_triangle_count(projected, pitted.F);
  EXPECT_GT(initially_folded, 50);  // the test really starts from a folded map
  SphericalParameterization p = spherical_parameterization(pitted.V, pitted.F);
  EXPECT_EQ(folded_triangle_count(p.sphere, pitted.F), 0);
  EXPECT_LT(p.residual, 1e-9);
  std::cout << "pitted sphere: " << pitted.V.rows() << " vertices, " << initially_folded
            << " folded at the start, " << p.sweeps << " iterations\n";
}

TEST(SphericalParameterization, BrokenInputIsRejected) {
  TriangleMesh ico = icosphere(0);
  EXPECT_THROW(spherical_parameterization(ico.V, Triangles(0, 3)), InvalidInputError);
  Vertices doubled = ico.V;
  doubled.row(1) = doubled.row(0);  // edge (0, 1) of zero length
  EXPECT_THROW(spherical_parameterization(doubled, ico.F), InvalidInputError);
  Vertices extra(13, 3);
  extra << ico.V, Eigen::RowVector3d(0.1, 0.2, 0.3);  // vertex 12 in no triangle
  EXPECT_THROW(spherical_parameterization(extra, ico.F), InvalidInputError);
  SphericalParameterizationOptions options;
  options.max_sweeps = 1;
  options.tolerance = 1e-300;
  EXPECT_THROW(spherical_parameterization(icosphere(2).V * 1.0, icosphere(2).F, options), SolverError);
}

// The ICT head, read once for the suite.
class IctSphere : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { head_ = new PolygonMesh(read_obj(test::ict_kit() / "generic_neutral_mesh.obj")); }
  static void TearDownTestSuite() {
    delete head_;
    head_ = nullptr;
  }
  static const std::vector<int>& markers() {
    static const std::vector<int> four{348, 1643, 2589, 971};  // FH_R, FH_C, FH_L, NOSE_BRIDGE
    return four;
  }
  static PolygonMesh* head_;
};

PolygonMesh* IctSphere::head_ = nullptr;

TEST_F(IctSphere, FaceAndHeadAreFoldFree) {
  // Face and head (0–11247) with the mouth and eye sockets left out: four capped holes.
  SurfacePreparationOptions options;
  for (int v = 11248; v <= 14061; ++v) options.excluded_vertices.push_back(v);
  const PreparedSurface skin = prepare_surface(*head_, markers(), options);
  ASSERT_EQ(skin.V.rows(), 11252);
  Vertices projected = skin.V.rowwise() - (skin.V.colwise().minCoeff() + skin.V.colwise().maxCoeff()) / 2;
  projected.rowwise().normalize();
  const int initially_folded = folded_triangle_count(projected, skin.F);
  EXPECT_GT(initially_folded, 0);

  const auto start = std::chrono::steady_clock::now();
  SphericalParameterization p = spherical_parameterization(skin.V, skin.F);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  expect_unit_rows(p.sphere);
  EXPECT_EQ(p.folded, 0);
  EXPECT_EQ(folded_triangle_count(p.sphere, skin.F), 0);
  EXPECT_LT(p.residual, 1e-9);
  std::cout << "ICT face and head: " << skin.V.rows() << " vertices, " << skin.F.rows() << " triangles, "
            << initially_folded << " folded at the start; " << p.sweeps << " iterations, residual "
            << p.residual << ", " << p.folded << " folded, " << seconds << " s\n";
}

TEST_F(IctSphere, SkinWithMouthSocketConvergesFolded) {
  // The whole skin part (0–14061, neck capped) is a topological sphere, but its mouth
  // socket, a bag behind the closed lips, is squeezed into the slit the lip contact
  // loop becomes on the sphere: the centred fixed point of eq. (1)–(2) with these
  // weights has about 580 folded triangles, all in the socket (11248–13293), and the
  // Gauss–Seidel sweep reaches the same state. The error must say so, with the count.
  const PreparedSurface skin = prepare_surface(*head_, markers());
  ASSERT_EQ(skin.V.rows(), 14063);
  try {
    spherical_parameterization(skin.V, skin.F);
    FAIL() << "the mouth socket unexpectedly maps fold-free; make this test the fold-free one";
  } catch (const SolverError& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("folded"), std::string::npos) << message;
    std::cout << message << "\n";
  }
}

}  // namespace
}  // namespace facerelay
