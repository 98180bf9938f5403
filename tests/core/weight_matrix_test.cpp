#include "core/weight_matrix.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <random>
#include <vector>

#include "core/errors.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "test_data.h"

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
      Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>(motion.data(),
                                                                                 cols, 3)
          .cast<double>();
  const Eigen::MatrixXd R =
      Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>(rest.data(), rows,
                                                                                 3)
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

/// A matrix with every run kind CompiledWeights makes, and their edges: long and short
/// constant runs (one key, zero rows), copies of earlier rows in runs long and short,
/// compute runs of lengths that leave partial slices, and a copy as the last vertex.
Eigen::SparseMatrix<double, Eigen::RowMajor> structured_weights(int cols, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> key(0, cols - 1);
  std::uniform_int_distribution<int> length(2, 22);
  std::uniform_real_distribution<double> w(-0.2, 1.0);
  std::vector<std::vector<std::pair<int, double>>> rows;
  auto compute = [&](int n) {
    for (int i = 0; i < n; ++i) {
      std::map<int, double> row;
      for (int e = length(rng); e > 0; --e) row[key(rng)] = w(rng);
      if (row.size() < 2) row[(row.begin()->first + 1) % cols] = 0.5;
      rows.emplace_back(row.begin(), row.end());
    }
  };
  auto constant = [&](int n, int k, double weight) {
    for (int i = 0; i < n; ++i) {
      rows.push_back(weight == 0.0 ? std::vector<std::pair<int, double>>{}
                                   : std::vector<std::pair<int, double>>{{k, weight}});
    }
  };
  auto copy = [&](int n) {
    std::uniform_int_distribution<std::size_t> pick(0, rows.size() - 1);
    for (int i = 0; i < n; ++i) {
      std::size_t s = pick(rng);
      while (rows[s].size() < 2) s = pick(rng);
      rows.push_back(rows[s]);
    }
  };
  compute(37);
  constant(1, 3, 1.0);  // a marker inside the skin
  compute(100);
  constant(300, 5, 1.0);
  constant(5, 6, 0.75);
  constant(200, 0, 0.0);
  copy(150);
  compute(3);
  copy(4);
  constant(40, 7, 0.3);
  compute(61);
  copy(60);
  constant(9, 0, 0.0);
  copy(1);  // the last vertex: a copy
  Eigen::SparseMatrix<double, Eigen::RowMajor> W(static_cast<Eigen::Index>(rows.size()), cols);
  std::vector<Eigen::Triplet<double>> t;
  for (std::size_t r = 0; r < rows.size(); ++r)
    for (const auto& [k, v] : rows[r]) t.emplace_back(static_cast<int>(r), k, v);
  W.setFromTriplets(t.begin(), t.end());
  return W;
}

/// The per-coordinate float rounding bound CompiledWeights documents, against the
/// exact value computed in double: (n_v + 4) · 2⁻²⁴ · (|rest_v| + |rest_s| + |rest_v − rest_s|
/// + Σ|w||m|), s the first earlier vertex with an equal row (v if none).
void expect_within_rounding(const WeightMatrix& W, const std::vector<float>& rest,
                            const std::vector<float>& motion, const std::vector<float>& out,
                            const char* what) {
  std::map<std::vector<std::pair<std::uint16_t, float>>, std::uint32_t> first;
  const double u = std::ldexp(1.0, -24);
  int failures = 0;
  double worst = 0.0;  // the largest error as a fraction of its bound
  for (std::uint32_t v = 0; v < W.rows; ++v) {
    std::vector<std::pair<std::uint16_t, float>> row;
    for (std::uint32_t e = W.row_offsets[v]; e < W.row_offsets[v + 1]; ++e)
      row.emplace_back(W.key[e], W.weight[e]);
    const std::uint32_t s = first.emplace(row, v).first->second;
    const double n = static_cast<double>(row.size());
    for (int c = 0; c < 3; ++c) {
      double exact = rest[3 * v + c], scale = 0.0;
      for (const auto& [k, w] : row) {
        exact += static_cast<double>(w) * motion[3 * k + c];
        scale += std::abs(static_cast<double>(w) * motion[3 * k + c]);
      }
      const double rv = rest[3 * v + c], rs = rest[3 * s + c];
      const double bound = (n + 4) * u * (std::abs(rv) + std::abs(rs) + std::abs(rv - rs) + scale);
      const double error = std::abs(out[3 * v + c] - exact);
      worst = std::max(worst, error / bound);
      if (!(error <= bound) && ++failures <= 5) {
        ADD_FAILURE() << what << ": vertex " << v << " coordinate " << c << ": " << out[3 * v + c]
                      << " vs exact " << exact << ", error " << error << " > bound " << bound;
      }
    }
  }
  EXPECT_EQ(failures, 0) << what;
  ::testing::Test::RecordProperty(std::string(what) + "_worst_error_over_bound",
                                  std::to_string(worst));
}

std::vector<float> random_floats(std::size_t n, float scale, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> d(0.0f, scale);
  std::vector<float> x(n);
  for (auto& v : x) v = d(rng);
  return x;
}

TEST(CompiledWeights, EqualsDoubleReferenceWithinRoundingOnEveryPath) {
  const int cols = 39;
  const WeightMatrix W = weight_matrix(structured_weights(cols, 11));
  const std::vector<float> rest = random_floats(3 * W.rows, 10.0f, 5);
  const std::vector<float> motion = random_floats(3 * cols, 1.0f, 6);
  std::vector<float> reference(rest.size());
  apply_weights(W, rest, motion, reference);
  expect_within_rounding(W, rest, motion, reference, "apply_weights");
  for (KernelIsa isa : {KernelIsa::generic, KernelIsa::avx2_fma, KernelIsa::best}) {
    const CompiledWeights compiled(W, rest, isa);
    std::vector<float> out(rest.size(), std::nanf(""));
    compiled.apply(motion, out);
    expect_within_rounding(W, rest, motion, out,
                           compiled.isa() == KernelIsa::generic ? "generic" : "avx2_fma");
  }
}

TEST(CompiledWeights, FindsTheRunKindsAndCountsTheirBytes) {
  const WeightMatrix W = weight_matrix(structured_weights(39, 11));
  const std::vector<float> rest(3 * W.rows, 1.0f);
  const CompiledWeights compiled(W, rest);
  const CompiledWeights::Stats s = compiled.stats();
  EXPECT_EQ(s.compute_vertices + s.constant_vertices + s.copy_vertices, W.rows);
  // 300 + 200 + 40 + 9 constant (the 5-row run of 0.75 and the lone marker are short);
  // 150 + 60 copies (the 4 and the last 1 are short).
  EXPECT_EQ(s.constant_vertices, 549u);
  EXPECT_EQ(s.copy_vertices, 210u);
  EXPECT_EQ(s.compute_vertices, W.rows - 549u - 210u);
  EXPECT_GE(s.slice_keys, s.slices);
  EXPECT_GT(compiled.touched_bytes(), 8 * sizeof(float) * s.slice_keys + 24 * W.rows);
}

TEST(CompiledWeights, IsDeterministicAndIgnoresTheOldOutput) {
  const WeightMatrix W = weight_matrix(structured_weights(39, 12));
  const std::vector<float> rest = random_floats(3 * W.rows, 10.0f, 1);
  const std::vector<float> motion = random_floats(3 * 39, 1.0f, 2);
  const CompiledWeights compiled(W, rest);
  std::vector<float> a(rest.size(), 0.0f), b(rest.size(), std::nanf(""));
  compiled.apply(motion, a);
  compiled.apply(motion, b);
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)), 0);
  // Zero motion gives the rest positions bit for bit (the Remapper's neutral frame).
  const std::vector<float> still(3 * 39, 0.0f);
  compiled.apply(still, a);
  EXPECT_EQ(std::memcmp(a.data(), rest.data(), a.size() * sizeof(float)), 0);
}

TEST(CompiledWeights, ConstantRowsRoundLikeTheCsrKernel) {
  // Empty rows copy the rest, single-entry rows add w · m: the same bits as apply_weights.
  std::vector<Eigen::Triplet<double>> t;
  for (int r = 0; r < 40; ++r)
    if (r >= 20) t.emplace_back(r, 1, 0.3);
  Eigen::SparseMatrix<double, Eigen::RowMajor> S(40, 2);
  S.setFromTriplets(t.begin(), t.end());
  const WeightMatrix W = weight_matrix(S);
  const std::vector<float> rest = random_floats(120, 10.0f, 3);
  const std::vector<float> motion = random_floats(6, 1.0f, 4);
  std::vector<float> reference(120), out(120);
  apply_weights(W, rest, motion, reference);
  for (KernelIsa isa : {KernelIsa::generic, KernelIsa::best}) {
    CompiledWeights(W, rest, isa).apply(motion, out);
    EXPECT_EQ(std::memcmp(out.data(), reference.data(), out.size() * sizeof(float)), 0);
  }
}

/// Compute slices whose key sets repeat, so CompiledWeights groups them: 64 slices of
/// one key set (16 groups of 4), slices whose keys are a subset of another's, odd and even
/// key counts (the two-keys-per-step loops' tails), and compute runs that end in partial
/// slices (3 and 5 rows) between constant runs.
Eigen::SparseMatrix<double, Eigen::RowMajor> grouped_weights(int cols, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> w(-0.2, 1.0);
  std::vector<std::vector<std::pair<int, double>>> rows;
  auto slices = [&](int n, const std::vector<int>& keys) {
    for (int r = 0; r < 8 * n; ++r) {
      std::vector<std::pair<int, double>> row;
      for (int k : keys)
        if (row.size() < 2 || (rng() % 4) != 0) row.emplace_back(k, w(rng));
      rows.push_back(std::move(row));
    }
  };
  auto partial = [&](int n, const std::vector<int>& keys) {
    for (int r = 0; r < n; ++r) {
      std::vector<std::pair<int, double>> row;
      for (int k : keys) row.emplace_back(k, w(rng));
      rows.push_back(std::move(row));
    }
  };
  auto constant = [&](int n) {
    for (int r = 0; r < n; ++r) rows.push_back({{1, 0.5}});
  };
  slices(64, {0, 2, 3, 5, 8, 9, 11, 12, 14});  // 9 keys: odd
  slices(5, {2, 3, 5, 8});                     // a subset of the first set
  slices(6, {1, 4, 6, 7, 10, 13});             // 6 keys: even
  partial(3, {1, 4, 6, 7, 10, 13});            // a compute run ending in 3 rows
  constant(12);
  slices(3, {0, 15, 16});
  partial(5, {0, 15, 16, 17, 18});  // 5 rows
  constant(9);
  slices(7, {19, 20, 21, 22, 23, 24, 25});
  partial(3, {19, 20, 21});  // the last rows: a partial slice at the mesh's end
  Eigen::SparseMatrix<double, Eigen::RowMajor> W(static_cast<Eigen::Index>(rows.size()), cols);
  std::vector<Eigen::Triplet<double>> t;
  for (std::size_t r = 0; r < rows.size(); ++r)
    for (const auto& [k, v] : rows[r]) t.emplace_back(static_cast<int>(r), k, v);
  W.setFromTriplets(t.begin(), t.end());
  return W;
}

TEST(CompiledWeights, GroupsOfSlicesWithinRoundingOnEveryPath) {
  const int cols = 26;
  const WeightMatrix W = weight_matrix(grouped_weights(cols, 4));
  const std::vector<float> rest = random_floats(3 * W.rows, 10.0f, 7);
  const std::vector<float> motion = random_floats(3 * cols, 1.0f, 8);
  const CompiledWeights::Stats s = CompiledWeights(W, rest, KernelIsa::generic).stats();
  EXPECT_EQ(s.constant_vertices, 21u);
  EXPECT_EQ(s.copy_vertices, 0u);
  EXPECT_EQ(s.slices, 64u + 5u + 7u + 3u + 1u + 7u + 1u);
  // The 64 slices of one key set alone make 16 groups of 4; the rest can only add groups.
  EXPECT_GE(s.groups, 16u + 1u);
  EXPECT_LT(s.groups, s.slices / 2);
  for (KernelIsa isa : {KernelIsa::generic, KernelIsa::avx2_fma}) {
    const CompiledWeights compiled(W, rest, isa);
    EXPECT_EQ(compiled.stats().groups, s.groups);  // the layout is the same on every path
    std::vector<float> out(rest.size(), std::nanf(""));
    compiled.apply(motion, out);
    expect_within_rounding(
        W, rest, motion, out,
        compiled.isa() == KernelIsa::generic ? "grouped generic" : "grouped avx2_fma");
    // Zero motion gives the rest positions bit for bit on every path.
    const std::vector<float> still(3 * cols, 0.0f);
    compiled.apply(still, out);
    EXPECT_EQ(std::memcmp(out.data(), rest.data(), out.size() * sizeof(float)), 0);
  }
}

TEST(CompiledWeights, RejectsMismatchedInput) {
  const WeightMatrix W = weight_matrix(random_weights(10, 4, 1));
  EXPECT_THROW(CompiledWeights(W, std::vector<float>(29)), InvalidInputError);
  WeightMatrix bad = W;
  bad.key[0] = 4;
  EXPECT_THROW(CompiledWeights(bad, std::vector<float>(30)), InvalidInputError);
}

TEST(CompiledWeights, IctHeadRigWithinRounding) {
  const PolygonMesh target = read_obj(test::ict_kit() / "identities/target_a.obj");
  const MarkerLayout layout = read_marker_layout(test::ict_kit() / "markers/ict39.json");
  const BuildResult build = build_weights(target, layout, ict_rig_build_options());
  const Rig rig = make_rig(target, layout, build, "target_a");
  const std::vector<float> motion = random_floats(3 * rig.marker_count(), 0.5f, 9);
  for (KernelIsa isa : {KernelIsa::generic, KernelIsa::best}) {
    const CompiledWeights compiled(rig.W, rig.rest, isa);
    std::vector<float> out(rig.rest.size());
    compiled.apply(motion, out);
    expect_within_rounding(rig.W, rig.rest, motion, out, "ict");
    if (isa == KernelIsa::generic) {
      // The zero rows of the upper teeth and eyeballs are constant runs; the sockets
      // and lashes, which copy skin rows, mostly copies.
      const CompiledWeights::Stats s = compiled.stats();
      EXPECT_EQ(s.compute_vertices + s.constant_vertices + s.copy_vertices, rig.vertex_count);
      EXPECT_GT(s.constant_vertices, 5000u);
      EXPECT_GT(s.copy_vertices, 4000u);
      std::printf(
          "ICT head: %u compute, %u constant, %u copy vertices; %u slices, %u slice keys; %zu "
          "bytes touched\n",
          s.compute_vertices, s.constant_vertices, s.copy_vertices, s.slices, s.slice_keys,
          compiled.touched_bytes());
      RecordProperty("slices", std::to_string(s.slices));
      RecordProperty("slice_keys", std::to_string(s.slice_keys));
      RecordProperty("touched_bytes", std::to_string(compiled.touched_bytes()));
    }
  }
}

}  // namespace
}  // namespace facerelay
