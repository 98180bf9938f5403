#include "core/weight_matrix.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <iterator>
#include <limits>
#include <map>
#include <string>
#include <utility>

#include "core/cpu_features.h"
#include "core/errors.h"
#include "core/weight_kernels.h"

namespace facerelay {
namespace {

constexpr std::uint32_t kShortestRun = 8;  // shorter constant/copy runs become compute

using namespace weight_kernels;

/// A row's entries as (key, weight bits), for finding equal rows.
using RowKey = std::vector<std::pair<std::uint16_t, std::uint32_t>>;

/// Up to 8 consecutive compute rows and the sorted union of their keys.
struct Slice {
  std::uint32_t first;
  std::uint32_t lanes;
  std::vector<std::uint16_t> keys;
};

/// |a ∪ b| of two ascending key lists.
std::size_t union_size(const std::vector<std::uint16_t>& a, const std::vector<std::uint16_t>& b) {
  std::size_t n = 0, i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    const std::uint16_t x = a[i], y = b[j];
    i += x <= y;
    j += y <= x;
    ++n;
  }
  return n + (a.size() - i) + (b.size() - j);
}

/// The relative time of one key of a group of 1 … kMaxGroup slices (the AVX2 kernel's, one
/// slice's key = 1): the motion broadcasts are shared, the weight loads and FMAs are not.
constexpr double kGroupKeyCost[kMaxGroup + 1] = {0.0, 1.0, 1.6, 2.1, 2.6};
/// How many of the next slices (by key count) a group looks at for a partner.
constexpr std::size_t kPartnerWindow = 64;

/// The slices (indices) in groups of 1 … kMaxGroup, greedily: largest key sets first,
/// each takes the partner among the next kPartnerWindow whose keys add the fewest to
/// the group's, while the shared broadcasts save more than the partner's extra zero
/// weights cost (kGroupKeyCost). Deterministic: ties go to the earlier slice.
std::vector<std::vector<std::uint32_t>> group_slices(const std::vector<Slice>& slices) {
  const std::size_t S = slices.size();
  std::vector<std::uint32_t> order(S);
  for (std::uint32_t i = 0; i < S; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
    return slices[a].keys.size() > slices[b].keys.size();
  });
  // The slices not yet in a group, as a doubly linked list over positions in `order`.
  std::vector<std::size_t> next(S + 1), prev(S + 1);
  for (std::size_t p = 0; p <= S; ++p) {
    next[p] = p + 1;
    prev[p] = p == 0 ? S : p - 1;
  }
  std::size_t head = 0;  // first position still free (S: none)
  auto take = [&](std::size_t p) {
    if (p == head) head = next[p];
    if (prev[p] != S) next[prev[p]] = next[p];
    if (next[p] < S) prev[next[p]] = prev[p];
  };
  std::vector<std::vector<std::uint32_t>> groups;
  std::vector<std::uint16_t> keys, merged;
  while (head < S) {
    const std::size_t p = head;
    take(p);
    std::vector<std::uint32_t> group{order[p]};
    keys = slices[order[p]].keys;
    while (group.size() < kMaxGroup) {
      std::size_t best = S, best_union = 0, seen = 0;
      for (std::size_t q = head; q < S && seen < kPartnerWindow; q = next[q], ++seen) {
        const std::size_t u = union_size(keys, slices[order[q]].keys);
        if (best == S || u < best_union) {
          best = q;
          best_union = u;
        }
      }
      if (best == S) break;
      const std::size_t g = group.size();
      const double alone = kGroupKeyCost[g] * static_cast<double>(keys.size()) +
                           kGroupKeyCost[1] * static_cast<double>(slices[order[best]].keys.size());
      if (kGroupKeyCost[g + 1] * static_cast<double>(best_union) >= alone) break;
      take(best);
      group.push_back(order[best]);
      const std::vector<std::uint16_t>& add = slices[order[best]].keys;
      merged.clear();
      std::set_union(keys.begin(), keys.end(), add.begin(), add.end(), std::back_inserter(merged));
      keys.swap(merged);
    }
    groups.push_back(std::move(group));
  }
  return groups;
}

}  // namespace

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

namespace facerelay {

CompiledWeights::CompiledWeights(const WeightMatrix& W, std::span<const float> rest, KernelIsa isa)
    : rows_(W.rows), cols_(W.cols), rest_(rest.begin(), rest.end()) {
  const std::string who = "CompiledWeights: ";
  if (rest.size() != 3 * static_cast<std::size_t>(W.rows)) {
    throw InvalidInputError(who + std::to_string(rest.size()) + " rest floats for " +
                            std::to_string(W.rows) + " rows (want 3 per row)");
  }
  if (W.row_offsets.size() != static_cast<std::size_t>(W.rows) + 1 || W.row_offsets[0] != 0 ||
      W.row_offsets.back() != W.weight.size() || W.key.size() != W.weight.size()) {
    throw InvalidInputError(who + "row_offsets, key and weight sizes do not fit " +
                            std::to_string(W.rows) + " rows");
  }
  for (std::uint32_t r = 0; r < W.rows; ++r) {
    if (W.row_offsets[r + 1] < W.row_offsets[r]) {
      throw InvalidInputError(who + "row_offsets decrease at row " + std::to_string(r));
    }
  }
  for (std::size_t e = 0; e < W.key.size(); ++e) {
    if (W.key[e] >= W.cols) {
      throw InvalidInputError(who + "key " + std::to_string(W.key[e]) + " of entry " +
                              std::to_string(e) + " is not below " + std::to_string(W.cols));
    }
  }
  isa_ = isa == KernelIsa::generic ? KernelIsa::generic
         : cpu_has_avx2_fma()      ? KernelIsa::avx2_fma
                                   : KernelIsa::generic;

  // Classify every row: constant (at most one entry), a copy of an earlier row, or compute.
  const std::uint32_t V = W.rows;
  std::vector<RunKind> kind(V, RunKind::compute);
  std::vector<std::uint32_t> source(V, 0);
  std::map<RowKey, std::uint32_t> first_row;
  RowKey row;
  for (std::uint32_t v = 0; v < V; ++v) {
    const std::uint32_t b = W.row_offsets[v], e = W.row_offsets[v + 1];
    if (e - b <= 1) {
      kind[v] = RunKind::constant;
      continue;
    }
    row.clear();
    for (std::uint32_t i = b; i < e; ++i)
      row.emplace_back(W.key[i], std::bit_cast<std::uint32_t>(W.weight[i]));
    const auto [it, inserted] = first_row.emplace(row, v);
    if (!inserted) {
      kind[v] = RunKind::copy;
      source[v] = it->second;
    }
  }
  auto same_run = [&](std::uint32_t a, std::uint32_t b) {
    if (kind[a] != kind[b]) return false;
    if (kind[a] != RunKind::constant) return true;
    const std::uint32_t na = W.row_offsets[a + 1] - W.row_offsets[a];
    const std::uint32_t nb = W.row_offsets[b + 1] - W.row_offsets[b];
    const float wa = na == 0 ? 0.0f : W.weight[W.row_offsets[a]];
    const float wb = nb == 0 ? 0.0f : W.weight[W.row_offsets[b]];
    if (wa == 0.0f || wb == 0.0f) return wa == 0.0f && wb == 0.0f;
    return W.key[W.row_offsets[a]] == W.key[W.row_offsets[b]] &&
           std::bit_cast<std::uint32_t>(wa) == std::bit_cast<std::uint32_t>(wb);
  };
  // Short constant and copy runs become compute (fewer partial slices).
  for (std::uint32_t v = 0; v < V;) {
    std::uint32_t end = v + 1;
    while (end < V && same_run(v, end)) ++end;
    if (kind[v] != RunKind::compute && end - v < kShortestRun) {
      for (std::uint32_t u = v; u < end; ++u) kind[u] = RunKind::compute;
    }
    v = end;
  }

  std::vector<Slice> slices;
  for (std::uint32_t v = 0; v < V;) {
    std::uint32_t end = v + 1;
    while (end < V && same_run(v, end)) ++end;
    Run run;
    run.kind = kind[v];
    run.first = v;
    run.count = end - v;
    if (run.kind == RunKind::constant) {
      if (W.row_offsets[v + 1] > W.row_offsets[v]) {
        run.key = W.key[W.row_offsets[v]];
        run.weight = W.weight[W.row_offsets[v]];
      }
    } else if (run.kind == RunKind::copy) {
      run.index = static_cast<std::uint32_t>(copy_source_.size());
      for (std::uint32_t u = v; u < end; ++u) {
        copy_source_.push_back(source[u]);
        for (std::uint32_t c = 0; c < 3; ++c) copy_rest_.push_back(rest[3 * std::size_t{u} + c]);
        copy_rest_.push_back(0.0f);
        for (std::uint32_t c = 0; c < 3; ++c)
          copy_rest_.push_back(rest[3 * std::size_t{source[u]} + c]);
        copy_rest_.push_back(0.0f);
      }
    } else {
      for (std::uint32_t s = v; s < end; s += kLanes) {
        Slice slice{s, std::min(kLanes, end - s), {}};
        for (std::uint32_t i = W.row_offsets[s]; i < W.row_offsets[s + slice.lanes]; ++i)
          slice.keys.push_back(W.key[i]);
        std::sort(slice.keys.begin(), slice.keys.end());
        slice.keys.erase(std::unique(slice.keys.begin(), slice.keys.end()), slice.keys.end());
        slices.push_back(std::move(slice));
      }
    }
    runs_.push_back(run);
    v = end;
  }
  // Groups in order of size and key count (then their first slice), so the dispatch on
  // the size and the key loop's trip count repeat and their branches predict; each slice
  // writes its own vertices, so the order is free.
  std::vector<std::vector<std::uint32_t>> groups = group_slices(slices);
  std::vector<std::vector<std::uint16_t>> group_keys(groups.size());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    for (std::uint32_t i : groups[g]) {
      const std::vector<std::uint16_t>& add = slices[i].keys;
      std::vector<std::uint16_t> merged;
      std::set_union(group_keys[g].begin(), group_keys[g].end(), add.begin(), add.end(),
                     std::back_inserter(merged));
      group_keys[g].swap(merged);
    }
  }
  std::vector<std::size_t> group_order(groups.size());
  for (std::size_t g = 0; g < groups.size(); ++g) group_order[g] = g;
  std::stable_sort(group_order.begin(), group_order.end(), [&](std::size_t a, std::size_t b) {
    if (groups[a].size() != groups[b].size()) return groups[a].size() < groups[b].size();
    return group_keys[a].size() < group_keys[b].size();
  });
  group_begin_.push_back(0);
  for (std::size_t g : group_order) {
    const std::vector<std::uint16_t>& keys = group_keys[g];
    const std::size_t size = groups[g].size();
    const std::size_t base = slice_weight_.size();
    group_size_.push_back(static_cast<std::uint8_t>(size));
    slice_key_.insert(slice_key_.end(), keys.begin(), keys.end());
    slice_weight_.resize(base + kLanes * size * keys.size(), 0.0f);
    for (std::size_t i = 0; i < size; ++i) {
      const Slice& slice = slices[groups[g][i]];
      slice_first_.push_back(slice.first);
      slice_lanes_.push_back(static_cast<std::uint8_t>(slice.lanes));
      const std::size_t r = slice_rest_.size();
      slice_rest_.resize(r + 3 * kLanes, 0.0f);
      for (std::uint32_t l = 0; l < slice.lanes; ++l) {
        for (std::uint32_t c = 0; c < 3; ++c)
          slice_rest_[r + kLanes * c + l] = rest[3 * static_cast<std::size_t>(slice.first + l) + c];
      }
      for (std::uint32_t l = 0; l < slice.lanes; ++l) {
        const std::uint32_t row = slice.first + l;
        for (std::uint32_t e = W.row_offsets[row]; e < W.row_offsets[row + 1]; ++e) {
          const auto at = std::lower_bound(keys.begin(), keys.end(), W.key[e]);
          const std::size_t j = static_cast<std::size_t>(at - keys.begin());
          slice_weight_[base + kLanes * (size * j + i) + l] += W.weight[e];
        }
      }
    }
    group_begin_.push_back(static_cast<std::uint32_t>(slice_key_.size()));
  }
}

void CompiledWeights::apply(std::span<const float> motion, std::span<float> out) const {
  const KernelView k{rows_,
                     rest_.data(),
                     runs_.data(),
                     runs_.size(),
                     group_size_.size(),
                     slice_first_.data(),
                     slice_lanes_.data(),
                     group_size_.data(),
                     group_begin_.data(),
                     slice_key_.data(),
                     slice_weight_.data(),
                     slice_rest_.data(),
                     copy_source_.data(),
                     copy_rest_.data()};
#if FACERELAY_HAS_AVX2_PATH
  if (isa_ == KernelIsa::avx2_fma) {
    apply_avx2(k, motion.data(), out.data());
    return;
  }
#endif
  apply_generic(k, motion.data(), out.data());
}

CompiledWeights::Stats CompiledWeights::stats() const {
  Stats s;
  for (const Run& run : runs_) {
    if (run.kind == RunKind::compute) s.compute_vertices += run.count;
    if (run.kind == RunKind::constant) s.constant_vertices += run.count;
    if (run.kind == RunKind::copy) s.copy_vertices += run.count;
  }
  s.slices = static_cast<std::uint32_t>(slice_first_.size());
  s.groups = static_cast<std::uint32_t>(group_size_.size());
  s.slice_keys = static_cast<std::uint32_t>(slice_weight_.size() / kLanes);
  s.runs = static_cast<std::uint32_t>(runs_.size());
  return s;
}

std::size_t CompiledWeights::touched_bytes() const {
  const Stats s = stats();
  const std::size_t vertex = 3 * sizeof(float);
  return runs_.size() * sizeof(Run) + group_size_.size() +
         group_begin_.size() * sizeof(std::uint32_t) + slice_first_.size() * sizeof(std::uint32_t) +
         slice_lanes_.size() + slice_key_.size() * sizeof(std::uint16_t) +
         slice_weight_.size() * sizeof(float) + slice_rest_.size() * sizeof(float) +
         copy_source_.size() * sizeof(std::uint32_t) + copy_rest_.size() * sizeof(float) +
         s.constant_vertices * vertex  // rest read (compute and copy rows read their own copy)
         + s.copy_vertices * vertex    // the copies' sources' outputs read
         + cols_ * vertex              // motion read
         + static_cast<std::size_t>(rows_) * vertex;  // output written
}

}  // namespace facerelay
