#include "core/baseline_weights.h"

#include <gtest/gtest.h>

#include <Eigen/SparseCore>
#include <cmath>
#include <random>
#include <vector>

#include "core/errors.h"

namespace facerelay {
namespace {

/// An n by n grid of spacing h in the z = 0 plane, vertex (i, j) = i + n j at (i h, j h),
/// every square split along its (i, j)–(i+1, j+1) diagonal, counter-clockwise seen from +z.
struct Grid {
  int n = 0;
  Vertices V;
  Triangles F;
  int at(int i, int j) const { return i + n * j; }
  bool is_boundary(int i, int j) const { return i == 0 || j == 0 || i == n - 1 || j == n - 1; }
};

Grid grid(int n, double h) {
  Grid g;
  g.n = n;
  g.V.resize(n * n, 3);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) g.V.row(g.at(i, j)) << i * h, j * h, 0.0;
  }
  g.F.resize(2 * (n - 1) * (n - 1), 3);
  int t = 0;
  for (int j = 0; j + 1 < n; ++j) {
    for (int i = 0; i + 1 < n; ++i) {
      g.F.row(t++) << g.at(i, j), g.at(i + 1, j), g.at(i + 1, j + 1);
      g.F.row(t++) << g.at(i, j), g.at(i + 1, j + 1), g.at(i, j + 1);
    }
  }
  return g;
}

/// #V random points in the unit cube.
Vertices random_points(int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Vertices V(count, 3);
  for (int v = 0; v < count; ++v) V.row(v) << u(rng), u(rng), u(rng);
  return V;
}

void expect_unit_marker_rows(const Eigen::MatrixXd& W, const std::vector<int>& markers) {
  for (std::size_t k = 0; k < markers.size(); ++k) {
    for (Eigen::Index c = 0; c < W.cols(); ++c) {
      EXPECT_EQ(W(markers[k], c), c == static_cast<Eigen::Index>(k) ? 1.0 : 0.0)
          << "marker " << k << " column " << c;
    }
  }
}

TEST(NearestMarkerWeights, OneHotRowsOnTheNearestMarker) {
  const Vertices V = random_points(200, 3);
  const std::vector<int> markers{5, 17, 42, 99, 150};
  const Eigen::SparseMatrix<double> W = nearest_marker_weights(V, markers);
  ASSERT_EQ(W.rows(), 200);
  ASSERT_EQ(W.cols(), 5);
  const Eigen::MatrixXd dense(W);
  expect_unit_marker_rows(dense, markers);
  for (int v = 0; v < 200; ++v) {
    int nearest = 0;
    for (int k = 1; k < 5; ++k) {
      if ((V.row(v) - V.row(markers[k])).norm() < (V.row(v) - V.row(markers[nearest])).norm())
        nearest = k;
    }
    for (int k = 0; k < 5; ++k) EXPECT_EQ(dense(v, k), k == nearest ? 1.0 : 0.0) << v;
  }
  EXPECT_EQ(W.nonZeros(), 200);
}

TEST(NearestMarkerWeights, RejectsBadMarkers) {
  const Vertices V = random_points(10, 1);
  EXPECT_THROW(nearest_marker_weights(V, std::vector<int>{}), InvalidInputError);
  EXPECT_THROW(nearest_marker_weights(V, std::vector<int>{1, 10}), InvalidInputError);
  EXPECT_THROW(nearest_marker_weights(V, std::vector<int>{-1}), InvalidInputError);
  EXPECT_THROW(nearest_marker_weights(V, std::vector<int>{3, 3}), InvalidInputError);
}

TEST(RbfWeights, MarkersExactAndLinearFieldsReproducedEverywhere) {
  const Vertices V = random_points(300, 7);
  const std::vector<int> markers{0, 11, 23, 37, 58, 71, 90, 133, 201, 299};
  const Eigen::MatrixXd W = rbf_weights(V, markers);
  ASSERT_EQ(W.rows(), 300);
  ASSERT_EQ(W.cols(), 10);
  expect_unit_marker_rows(W, markers);

  // A global affine motion field d(x) = A x + b, sampled at the markers.
  Eigen::Matrix3d A;
  A << 0.3, -0.2, 0.1, 0.05, 0.4, -0.3, -0.1, 0.2, 0.25;
  const Eigen::RowVector3d b(0.7, -1.1, 0.4);
  Eigen::MatrixX3d motion(10, 3);
  for (int k = 0; k < 10; ++k) motion.row(k) = V.row(markers[k]) * A.transpose() + b;
  const Eigen::MatrixX3d field = W * motion;
  for (int v = 0; v < 300; ++v) {
    const Eigen::RowVector3d expected = V.row(v) * A.transpose() + b;
    EXPECT_LT((field.row(v) - expected).norm(), 1e-10) << v;
  }
  // Rows sum to one (constants are linear fields too).
  EXPECT_LT((W.rowwise().sum().array() - 1.0).abs().maxCoeff(), 1e-10);
}

TEST(RbfWeights, CoplanarMarkersAreSingular) {
  const Grid g = grid(5, 1.0);
  EXPECT_THROW(rbf_weights(g.V, std::vector<int>{0, 4, 12, 20, 24}), SolverError);
  EXPECT_THROW(rbf_weights(g.V, std::vector<int>{0, 4, 12}), InvalidInputError);
}

class BiharmonicOnGrid : public ::testing::Test {
 protected:
  static constexpr int kN = 21;
  static constexpr double kH = 0.5;
  void SetUp() override {
    g_ = grid(kN, kH);
    for (int j = 0; j < kN; ++j) {
      for (int i = 0; i < kN; ++i) {
        if (g_.is_boundary(i, j)) boundary_.push_back(g_.at(i, j));
      }
    }
    centre_ = g_.at(kN / 2, kN / 2);
    W_ = biharmonic_weights(g_.F, g_.V, std::vector<int>{centre_}, boundary_);
  }
  double w(int i, int j) const { return W_(g_.at(i, j), 0); }

  Grid g_;
  std::vector<int> boundary_;
  int centre_ = 0;
  Eigen::MatrixXd W_;
};

TEST_F(BiharmonicOnGrid, SymmetricBumpPeakingAtTheMarker) {
  ASSERT_EQ(W_.rows(), kN * kN);
  ASSERT_EQ(W_.cols(), 1);
  EXPECT_EQ(W_(centre_, 0), 1.0);
  for (int j = 0; j < kN; ++j) {
    for (int i = 0; i < kN; ++i) {
      if (g_.is_boundary(i, j)) {
        EXPECT_EQ(w(i, j), 0.0) << i << "," << j;
        continue;
      }
      if (g_.at(i, j) != centre_) {
        EXPECT_LT(w(i, j), 1.0) << i << "," << j;
      }
      EXPECT_GT(w(i, j), -0.1) << i << "," << j;
      // The triangulation is symmetric under the transpose and the point reflection.
      EXPECT_NEAR(w(i, j), w(j, i), 1e-9) << i << "," << j;
      EXPECT_NEAR(w(i, j), w(kN - 1 - i, kN - 1 - j), 1e-9) << i << "," << j;
    }
  }
  // Falls off along the axis from the centre.
  for (int i = kN / 2; i + 1 < kN; ++i) EXPECT_GT(w(i, kN / 2), w(i + 1, kN / 2)) << i;
}

TEST_F(BiharmonicOnGrid, SatisfiesTheDiscreteBiLaplaceEquation) {
  // On this grid the cotangent Laplacian is the 5-point stencil (the diagonals have
  // cot 90° = 0) and an interior vertex has mass h², so away from the boundary
  // (L M⁻¹ L x)_i is the 13-point biharmonic stencil over h².
  const auto laplacian = [&](int i, int j) {
    return w(i + 1, j) + w(i - 1, j) + w(i, j + 1) + w(i, j - 1) - 4.0 * w(i, j);
  };
  int checked = 0;
  for (int j = 2; j < kN - 2; ++j) {
    for (int i = 2; i < kN - 2; ++i) {
      if (g_.at(i, j) == centre_) continue;
      const double bilaplacian = laplacian(i + 1, j) + laplacian(i - 1, j) + laplacian(i, j + 1) +
                                 laplacian(i, j - 1) - 4.0 * laplacian(i, j);
      EXPECT_NEAR(bilaplacian, 0.0, 1e-10) << i << "," << j;
      ++checked;
    }
  }
  EXPECT_EQ(checked, (kN - 4) * (kN - 4) - 1);
}

TEST(BiharmonicWeights, MarkersExactUnusedVerticesZero) {
  Grid g = grid(9, 1.0);
  // Two extra vertices no triangle uses.
  g.V.conservativeResize(g.V.rows() + 2, 3);
  g.V.bottomRows(2) << 3.0, 3.0, 1.0, 4.0, 4.0, 1.0;
  std::vector<int> boundary;
  for (int j = 0; j < 9; ++j) {
    for (int i = 0; i < 9; ++i) {
      if (g.is_boundary(i, j)) boundary.push_back(g.at(i, j));
    }
  }
  const std::vector<int> markers{g.at(2, 2), g.at(6, 3), g.at(4, 6)};
  const Eigen::MatrixXd W = biharmonic_weights(g.F, g.V, markers, boundary);
  expect_unit_marker_rows(W, markers);
  EXPECT_TRUE(W.bottomRows(2).isZero(0.0));
  EXPECT_THROW(biharmonic_weights(g.F, g.V, std::vector<int>{81}, boundary), InvalidInputError);
  EXPECT_THROW(biharmonic_weights(g.F, g.V, std::vector<int>{0}, boundary), InvalidInputError);
}

TEST(BiharmonicWeights, FreeBoundaryReproducesConstantsAndRejectsUnanchoredParts) {
  // With no fixed vertex the energy's null space holds the constants, which the
  // markers pin: a common unit motion of all markers moves every vertex by one.
  const Grid g = grid(9, 1.0);
  const std::vector<int> markers{g.at(1, 1), g.at(7, 1), g.at(4, 7)};
  const Eigen::MatrixXd W = biharmonic_weights(g.F, g.V, markers, std::vector<int>{});
  EXPECT_LT((W.rowwise().sum().array() - 1.0).abs().maxCoeff(), 1e-8);
  EXPECT_THROW(biharmonic_weights(g.F, g.V, std::vector<int>{}, std::vector<int>{0}),
               InvalidInputError);
  // A second, disjoint grid with no constraint.
  Grid two = g;
  two.V.conservativeResize(2 * g.V.rows(), 3);
  two.V.bottomRows(g.V.rows()) = g.V.rowwise() + Eigen::RowVector3d(20.0, 0.0, 0.0);
  two.F.conservativeResize(2 * g.F.rows(), 3);
  two.F.bottomRows(g.F.rows()) = g.F.array() + static_cast<int>(g.V.rows());
  EXPECT_THROW(biharmonic_weights(two.F, two.V, markers, std::vector<int>{}), InvalidInputError);
}

}  // namespace
}  // namespace facerelay
