#include "core/weight_matrix.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "core/errors.h"

namespace facerelay {
namespace {

Eigen::SparseMatrix<double, Eigen::RowMajor> random_weights(int rows, int cols, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> key(0, cols - 1);
  std::uniform_real_distribution<double> w(0.0, 1.0);
  std::vector<Eigen::Triplet<double>> t;
  for (int r = 0; r < rows; ++r) {
    const int n = r % 5;  // some rows empty: vertices no key point moves
    for (int i = 0; i < n; ++i) t.emplace_back(r, key(rng), w(rng));
  }
  Eigen::SparseMatrix<double, Eigen::RowMajor> W(rows, cols);
  W.setFromTriplets(t.begin(), t.end());
  return W;
}

TEST(WeightMatrix, CompiledKernelEqualsSparseProduct) {
  const int rows = 500, cols = 39;
  const auto W = random_weights(rows, cols, 7);
  const WeightMatrix compiled = weight_matrix(W);
  std::mt19937 rng(3);
  std::normal_distribution<float> n(0.0f, 1.0f);
  std::vector<float> rest(3 * rows), motion(3 * cols), out(3 * rows);
  for (auto& x : rest) x = n(rng);
  for (auto& x : motion) x = n(rng);
  apply_weights(compiled, rest, motion, out);

  const Eigen::MatrixXd M =
      Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>(motion.data(), cols, 3)
          .cast<double>();
  const Eigen::MatrixXd R =
      Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>(rest.data(), rows, 3)
          .cast<double>();
  const Eigen::MatrixXd expected = R + W * M;
  for (int v = 0; v < rows; ++v) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(out[3 * v + c], expected(v, c), 1e-5) << v;
  }
}

TEST(WeightMatrix, RowWithoutEntriesKeepsTheRestPosition) {
  const auto W = random_weights(10, 4, 1);
  const WeightMatrix compiled = weight_matrix(W);
  ASSERT_EQ(compiled.row_offsets[1] - compiled.row_offsets[0], 0u);  // row 0 has no entry
  std::vector<float> rest(30, 2.5f), motion(12, 100.0f), out(30, 0.0f);
  apply_weights(compiled, rest, motion, out);
  EXPECT_EQ(out[0], 2.5f);
  EXPECT_EQ(out[1], 2.5f);
  EXPECT_EQ(out[2], 2.5f);
}

TEST(WeightMatrix, RoundTripsThroughEigenAndDropsTinyEntries) {
  std::vector<Eigen::Triplet<double>> t{{0, 0, 0.5}, {0, 1, 1e-9}, {1, 2, 0.25}};
  Eigen::SparseMatrix<double, Eigen::RowMajor> W(2, 3);
  W.setFromTriplets(t.begin(), t.end());
  const WeightMatrix compiled = weight_matrix(W, 1e-7);
  EXPECT_EQ(compiled.nonzeros(), 2u);
  const auto back = to_sparse(compiled);
  EXPECT_EQ(back.coeff(0, 0), 0.5);
  EXPECT_EQ(back.coeff(0, 1), 0.0);
  EXPECT_EQ(back.coeff(1, 2), 0.25);
}

TEST(WeightMatrix, RejectsNonFiniteWeights) {
  std::vector<Eigen::Triplet<double>> t{{0, 0, std::numeric_limits<double>::infinity()}};
  Eigen::SparseMatrix<double, Eigen::RowMajor> W(1, 1);
  W.setFromTriplets(t.begin(), t.end());
  EXPECT_THROW(weight_matrix(W), InvalidInputError);
}

}  // namespace
}  // namespace facerelay
