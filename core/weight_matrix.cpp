#include "core/weight_matrix.h"

#include <cmath>
#include <limits>
#include <string>

#include "core/errors.h"

namespace facerelay {

WeightMatrix weight_matrix(const Eigen::SparseMatrix<double, Eigen::RowMajor>& W,
                           double drop_below) {
  if (W.cols() > std::numeric_limits<std::uint16_t>::max()) {
    throw InvalidInputError("weight_matrix: " + std::to_string(W.cols()) +
                            " key points, at most 65535 are supported");
  }
  WeightMatrix out;
  out.rows = static_cast<std::uint32_t>(W.rows());
  out.cols = static_cast<std::uint32_t>(W.cols());
  out.row_offsets.reserve(W.rows() + 1);
  out.key.reserve(W.nonZeros());
  out.weight.reserve(W.nonZeros());
  for (Eigen::Index r = 0; r < W.outerSize(); ++r) {
    for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(W, r); it; ++it) {
      if (std::abs(it.value()) < drop_below) continue;
      if (!std::isfinite(it.value())) {
        throw InvalidInputError("weight_matrix: weight (" + std::to_string(r) + ", " +
                                std::to_string(it.col()) + ") is not finite");
      }
      out.key.push_back(static_cast<std::uint16_t>(it.col()));
      out.weight.push_back(static_cast<float>(it.value()));
    }
    out.row_offsets.push_back(static_cast<std::uint32_t>(out.weight.size()));
  }
  return out;
}

Eigen::SparseMatrix<double, Eigen::RowMajor> to_sparse(const WeightMatrix& W) {
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(W.nonzeros());
  for (std::uint32_t r = 0; r < W.rows; ++r) {
    for (std::uint32_t e = W.row_offsets[r]; e < W.row_offsets[r + 1]; ++e) {
      entries.emplace_back(r, W.key[e], W.weight[e]);
    }
  }
  Eigen::SparseMatrix<double, Eigen::RowMajor> S(W.rows, W.cols);
  S.setFromTriplets(entries.begin(), entries.end());
  return S;
}

void apply_weights(const WeightMatrix& W, std::span<const float> rest,
                   std::span<const float> motion, std::span<float> out) {
  const std::uint32_t* offsets = W.row_offsets.data();
  const std::uint16_t* key = W.key.data();
  const float* weight = W.weight.data();
  const float* m = motion.data();
  const float* r = rest.data();
  float* o = out.data();
  for (std::uint32_t v = 0; v < W.rows; ++v) {
    float x = r[3 * v + 0];
    float y = r[3 * v + 1];
    float z = r[3 * v + 2];
    for (std::uint32_t e = offsets[v], end = offsets[v + 1]; e < end; ++e) {
      const float w = weight[e];
      const float* mk = m + 3 * key[e];
      x += w * mk[0];
      y += w * mk[1];
      z += w * mk[2];
    }
    o[3 * v + 0] = x;
    o[3 * v + 1] = y;
    o[3 * v + 2] = z;
  }
}

}  // namespace facerelay
