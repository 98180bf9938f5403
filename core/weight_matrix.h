#pragma once
// The compiled form of a rig's interpolation: every step after the marker motion is
// linear (eq. (4) barycentric weights, eq. (5) band falloff, the lip masks, the
// smoothing of eq. (1) and the sub-meshes that follow the skin), so they fold into one
// sparse #V by #K matrix W. A frame is then `v = rest + W · m1`, with m1 the #K by 3
// retargeted key-point motions (eq. (6)).

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace facerelay {

/// W in compressed sparse rows with float weights: the layout the per-frame kernel
/// reads once, front to back. Row v holds the key points that move vertex v.
struct WeightMatrix {
  std::uint32_t rows = 0;             ///< #V, the rig's vertex count
  std::uint32_t cols = 0;             ///< #K, the key-point count
  std::vector<std::uint32_t> row_offsets{0};  ///< #V + 1
  std::vector<std::uint16_t> key;     ///< column (key point) of each entry
  std::vector<float> weight;          ///< value of each entry

  std::size_t nonzeros() const { return weight.size(); }
  friend bool operator==(const WeightMatrix&, const WeightMatrix&) = default;
};

/// Compiles a sparse matrix into the kernel's form, dropping entries with
/// |w| < `drop_below`.
/// \throw InvalidInputError when W has more than 65,535 columns.
WeightMatrix weight_matrix(const Eigen::SparseMatrix<double, Eigen::RowMajor>& W,
                           double drop_below = 1e-7);

/// The same matrix back in Eigen's sparse form (tests, offline tools).
Eigen::SparseMatrix<double, Eigen::RowMajor> to_sparse(const WeightMatrix& W);

/// The per-frame kernel: `out[v] = rest[v] + Σ_k W(v, k) · motion[k]` for every vertex.
/// `rest` and `out` are #V by 3 floats, vertex after vertex; `motion` is #K by 3.
/// No allocation, no branches on configuration; deterministic (fixed summation order).
/// \pre rest.size() == out.size() == 3 · W.rows, motion.size() == 3 · W.cols.
void apply_weights(const WeightMatrix& W, std::span<const float> rest,
                   std::span<const float> motion, std::span<float> out);

}  // namespace facerelay
