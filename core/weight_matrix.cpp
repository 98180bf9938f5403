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

namespace facerelay {
namespace {

constexpr std::uint32_t kLanes = 8;        // vertices per compute slice
constexpr std::uint32_t kShortestRun = 8;  // shorter constant/copy runs become compute
constexpr std::uint32_t kMaxGroup = 4;     // slices per group (3 accumulators each)

/// Raw pointers into a CompiledWeights, for the kernels below.
struct KernelView {
  std::uint32_t rows;
  const float* rest;
  const CompiledWeights::Run* runs;
  std::size_t run_count;
  std::size_t group_count;
  const std::uint32_t* slice_first;
  const std::uint8_t* slice_lanes;
  const std::uint8_t* group_size;
  const std::uint32_t* group_begin;
  const std::uint16_t* slice_key;
  const float* slice_weight;
  const float* slice_rest;
  const std::uint32_t* copy_source;
  const float* copy_rest;
};

// ---- Portable path: plain loops over the 8 lanes (GCC vectorises them to SSE2). ----

void compute_slices_generic(const KernelView& k, const float* m, float* out) {
  std::size_t s = 0;  // the group's first slice
  const float* w = k.slice_weight;
  for (std::size_t g = 0; g < k.group_count; ++g) {
    const std::uint32_t size = k.group_size[g];
    const std::uint32_t b = k.group_begin[g], e = k.group_begin[g + 1];
    for (std::uint32_t i = 0; i < size; ++i, ++s) {
      float ax[kLanes], ay[kLanes], az[kLanes];
      const float* r = k.slice_rest + 3 * kLanes * s;
      for (std::uint32_t l = 0; l < kLanes; ++l) {
        ax[l] = r[l];
        ay[l] = r[kLanes + l];
        az[l] = r[2 * kLanes + l];
      }
      for (std::uint32_t j = b; j < e; ++j) {
        const float* wj = w + kLanes * (size * (j - b) + i);
        const float* mk = m + 3 * static_cast<std::uint32_t>(k.slice_key[j]);
        const float mx = mk[0], my = mk[1], mz = mk[2];
        for (std::uint32_t l = 0; l < kLanes; ++l) {
          ax[l] += wj[l] * mx;
          ay[l] += wj[l] * my;
          az[l] += wj[l] * mz;
        }
      }
      const std::size_t v = k.slice_first[s];
      for (std::uint32_t l = 0; l < k.slice_lanes[s]; ++l) {
        out[3 * (v + l) + 0] = ax[l];
        out[3 * (v + l) + 1] = ay[l];
        out[3 * (v + l) + 2] = az[l];
      }
    }
    w += kLanes * size * (e - b);
  }
}

void constant_run_generic(const KernelView& k, const CompiledWeights::Run& run, const float* m,
                          float* out) {
  const std::size_t b = 3 * static_cast<std::size_t>(run.first);
  const std::size_t n = 3 * static_cast<std::size_t>(run.count);
  if (run.weight == 0.0f) {
    std::memcpy(out + b, k.rest + b, n * sizeof(float));
    return;
  }
  const float* mk = m + 3 * static_cast<std::uint32_t>(run.key);
  const float c[3] = {run.weight * mk[0], run.weight * mk[1], run.weight * mk[2]};
  for (std::size_t i = 0; i < n; i += 3) {
    out[b + i + 0] = k.rest[b + i + 0] + c[0];
    out[b + i + 1] = k.rest[b + i + 1] + c[1];
    out[b + i + 2] = k.rest[b + i + 2] + c[2];
  }
}

void copy_run_generic(const KernelView& k, const CompiledWeights::Run& run, float* out) {
  for (std::uint32_t i = 0; i < run.count; ++i) {
    const std::size_t v = run.first + i;
    const std::size_t s = k.copy_source[run.index + i];
    const float* r = k.copy_rest + 8 * (static_cast<std::size_t>(run.index) + i);
    for (std::size_t c = 0; c < 3; ++c) out[3 * v + c] = r[c] + (out[3 * s + c] - r[4 + c]);
  }
}

void apply_generic(const KernelView& k, const float* m, float* out) {
  compute_slices_generic(k, m, out);
  for (std::size_t r = 0; r < k.run_count; ++r) {
    const CompiledWeights::Run& run = k.runs[r];
    switch (run.kind) {
      case CompiledWeights::RunKind::compute:
        break;
      case CompiledWeights::RunKind::constant:
        constant_run_generic(k, run, m, out);
        break;
      case CompiledWeights::RunKind::copy:
        copy_run_generic(k, run, out);
        break;
    }
  }
}

#if FACERELAY_HAS_AVX2_PATH
// ---- AVX2 + FMA path, chosen at run time (the default build targets plain x86-64). ----
//
// The compute slices come first (group by group), then the constant runs, then the
// copies (whose sources are never copies). A copy loads its source's output and stores
// 16 bytes per vertex (its x y z and the next vertex's x: stored, it is overwritten when
// that vertex, the next of the same run, is written); only a run's last vertex is stored
// with 12 bytes. Full compute slices and constant blocks store exactly their 24 floats.

#define FACERELAY_AVX2 __attribute__((target("avx2,fma")))

/// x0…x7, y0…y7, z0…z7 → x0 y0 z0 x1 … z7 in three vectors (3 permutes, 6 blends).
/// The lane orders interleave_xyz permutes x, y and z by, made once per apply (in the
/// slice loop they would be loaded again for every slice).
struct Interleave {
  __m256i x, y, z;
};

FACERELAY_AVX2 inline Interleave interleave_order() {
  return {_mm256_setr_epi32(0, 3, 6, 1, 4, 7, 2, 5), _mm256_setr_epi32(5, 0, 3, 6, 1, 4, 7, 2),
          _mm256_setr_epi32(2, 5, 0, 3, 6, 1, 4, 7)};
}

FACERELAY_AVX2 inline void interleave_xyz(const Interleave& order, __m256 x, __m256 y, __m256 z,
                                          __m256& o0, __m256& o1, __m256& o2) {
  const __m256 xp = _mm256_permutevar8x32_ps(x, order.x);
  const __m256 yp = _mm256_permutevar8x32_ps(y, order.y);
  const __m256 zp = _mm256_permutevar8x32_ps(z, order.z);
  // Lanes 0, 3, 6 from the first, 1, 4, 7 (0x92) from the second, 2, 5 (0x24) the third.
  o0 = _mm256_blend_ps(_mm256_blend_ps(xp, yp, 0x92), zp, 0x24);
  o1 = _mm256_blend_ps(_mm256_blend_ps(zp, xp, 0x92), yp, 0x24);
  o2 = _mm256_blend_ps(_mm256_blend_ps(yp, zp, 0x92), xp, 0x24);
}

/// One slice's x, y and z sums, 8 lanes each.
struct Sums {
  __m256 x, y, z;
};

FACERELAY_AVX2 inline Sums zero_sums() {
  const __m256 zero = _mm256_setzero_ps();
  return {zero, zero, zero};
}

/// Slice s's rest positions, the sums' start.
FACERELAY_AVX2 inline Sums rest_sums(const KernelView& k, std::size_t s) {
  const float* r = k.slice_rest + 3 * kLanes * s;
  return {_mm256_loadu_ps(r), _mm256_loadu_ps(r + kLanes), _mm256_loadu_ps(r + 2 * kLanes)};
}

/// A key's motion, each coordinate broadcast to 8 lanes.
FACERELAY_AVX2 inline Sums broadcast_motion(const float* m, std::uint16_t key) {
  const float* mk = m + 3 * static_cast<std::uint32_t>(key);
  return {_mm256_broadcast_ss(mk + 0), _mm256_broadcast_ss(mk + 1), _mm256_broadcast_ss(mk + 2)};
}

/// a += w · b for the 8 weights at w.
FACERELAY_AVX2 inline void add_key(Sums& a, const float* w, const Sums& b) {
  const __m256 wv = _mm256_loadu_ps(w);
  a.x = _mm256_fmadd_ps(wv, b.x, a.x);
  a.y = _mm256_fmadd_ps(wv, b.y, a.y);
  a.z = _mm256_fmadd_ps(wv, b.z, a.z);
}

FACERELAY_AVX2 inline Sums add_sums(const Sums& a, const Sums& b) {
  return {_mm256_add_ps(a.x, b.x), _mm256_add_ps(a.y, b.y), _mm256_add_ps(a.z, b.z)};
}

/// Slice s's vertices from its sums (rest positions included).
FACERELAY_AVX2 inline void store_slice(const KernelView& k, const Interleave& order, std::size_t s,
                                       const Sums& a, float* out) {
  const std::size_t v = k.slice_first[s];
  const std::uint32_t lanes = k.slice_lanes[s];
  float* o = out + 3 * v;
  if (lanes == kLanes) {
    __m256 o0, o1, o2;
    interleave_xyz(order, a.x, a.y, a.z, o0, o1, o2);
    _mm256_storeu_ps(o + 0, o0);
    _mm256_storeu_ps(o + 8, o1);
    _mm256_storeu_ps(o + 16, o2);
  } else {
    alignas(32) float t[3 * kLanes];
    _mm256_store_ps(t, a.x);
    _mm256_store_ps(t + kLanes, a.y);
    _mm256_store_ps(t + 2 * kLanes, a.z);
    for (std::uint32_t l = 0; l < lanes; ++l) {
      o[3 * l + 0] = t[l];
      o[3 * l + 1] = t[kLanes + l];
      o[3 * l + 2] = t[2 * kLanes + l];
    }
  }
}

/// A group of `size` slices (1 … 4) from slice s, key-major: each key's motion is broadcast
/// once for all of them. The sums are named variables (an array would live in memory).
/// Groups of one or two slices take two keys per step into two sets of sums, so at
/// least six FMA chains are in flight; larger groups have nine or twelve with one.
template <std::uint32_t kSize>
FACERELAY_AVX2 void compute_group_avx2(const KernelView& k, const Interleave& order, std::size_t s,
                                       const std::uint16_t* key, std::uint32_t n, const float* w,
                                       const float* m, float* out) {
  constexpr std::uint32_t stride = kLanes * kSize;  // floats per group key
  // Each slice's first set of sums starts at its rest positions (the second, at zero).
  Sums a0 = rest_sums(k, s), a1 = zero_sums(), a2 = zero_sums(), a3 = zero_sums();
  if constexpr (kSize >= 2) a1 = rest_sums(k, s + 1);
  if constexpr (kSize >= 3) a2 = rest_sums(k, s + 2);
  if constexpr (kSize >= 4) a3 = rest_sums(k, s + 3);
  std::uint32_t j = 0;
  if constexpr (kSize <= 2) {
    // Two keys per step: slice 0 into a0 and a2, slice 1 into a1 and a3.
    for (; j + 2 <= n; j += 2) {
      const Sums b0 = broadcast_motion(m, key[j]);
      add_key(a0, w + stride * j, b0);
      if constexpr (kSize == 2) add_key(a1, w + stride * j + kLanes, b0);
      const Sums b1 = broadcast_motion(m, key[j + 1]);
      add_key(a2, w + stride * (j + 1), b1);
      if constexpr (kSize == 2) add_key(a3, w + stride * (j + 1) + kLanes, b1);
    }
  }
  for (; j < n; ++j) {
    const Sums b = broadcast_motion(m, key[j]);
    add_key(a0, w + stride * j, b);
    if constexpr (kSize >= 2) add_key(a1, w + stride * j + kLanes, b);
    if constexpr (kSize >= 3) add_key(a2, w + stride * j + 2 * kLanes, b);
    if constexpr (kSize >= 4) add_key(a3, w + stride * j + 3 * kLanes, b);
  }
  if constexpr (kSize <= 2) {
    store_slice(k, order, s, add_sums(a0, a2), out);
    if constexpr (kSize == 2) store_slice(k, order, s + 1, add_sums(a1, a3), out);
  } else {
    store_slice(k, order, s, a0, out);
    store_slice(k, order, s + 1, a1, out);
    store_slice(k, order, s + 2, a2, out);
    if constexpr (kSize == 4) store_slice(k, order, s + 3, a3, out);
  }
}

FACERELAY_AVX2 void compute_slices_avx2(const KernelView& k, const float* m, float* out) {
  const Interleave order = interleave_order();
  std::size_t s = 0;  // the group's first slice
  const float* w = k.slice_weight;
  for (std::size_t g = 0; g < k.group_count; ++g) {
    const std::uint32_t size = k.group_size[g];
    const std::uint32_t b = k.group_begin[g], n = k.group_begin[g + 1] - b;
    const std::uint16_t* key = k.slice_key + b;
    switch (size) {
      case 1:
        compute_group_avx2<1>(k, order, s, key, n, w, m, out);
        break;
      case 2:
        compute_group_avx2<2>(k, order, s, key, n, w, m, out);
        break;
      case 3:
        compute_group_avx2<3>(k, order, s, key, n, w, m, out);
        break;
      default:
        compute_group_avx2<4>(k, order, s, key, n, w, m, out);
        break;
    }
    s += size;
    w += kLanes * size * n;
  }
}

FACERELAY_AVX2 void constant_run_avx2(const KernelView& k, const CompiledWeights::Run& run,
                                      const float* m, float* out) {
  const std::size_t b = 3 * static_cast<std::size_t>(run.first);
  const std::size_t n = 3 * static_cast<std::size_t>(run.count);
  if (run.weight == 0.0f) {
    std::memcpy(out + b, k.rest + b, n * sizeof(float));
    return;
  }
  const float* mk = m + 3 * static_cast<std::uint32_t>(run.key);
  const float cx = run.weight * mk[0], cy = run.weight * mk[1], cz = run.weight * mk[2];
  const __m256 p0 = _mm256_setr_ps(cx, cy, cz, cx, cy, cz, cx, cy);
  const __m256 p1 = _mm256_setr_ps(cz, cx, cy, cz, cx, cy, cz, cx);
  const __m256 p2 = _mm256_setr_ps(cy, cz, cx, cy, cz, cx, cy, cz);
  const float* r = k.rest + b;
  float* o = out + b;
  std::size_t i = 0;
  for (; i + 24 <= n; i += 24) {
    _mm256_storeu_ps(o + i + 0, _mm256_add_ps(_mm256_loadu_ps(r + i + 0), p0));
    _mm256_storeu_ps(o + i + 8, _mm256_add_ps(_mm256_loadu_ps(r + i + 8), p1));
    _mm256_storeu_ps(o + i + 16, _mm256_add_ps(_mm256_loadu_ps(r + i + 16), p2));
  }
  for (; i < n; i += 3) {
    o[i + 0] = r[i + 0] + cx;
    o[i + 1] = r[i + 1] + cy;
    o[i + 2] = r[i + 2] + cz;
  }
}

FACERELAY_AVX2 void copy_run_avx2(const KernelView& k, const CompiledWeights::Run& run,
                                  float* out) {
  // The run's last vertex takes a 12-byte store (what follows may be written already);
  // every other one 16 bytes.
  const std::uint32_t wide = run.count - 1;
  // One 32-byte load brings the copy's rest and its source's (copy_rest_), so a copy
  // loads three times (source, rests, source output) instead of four.
  const std::uint32_t* source = k.copy_source + run.index;
  const float* r = k.copy_rest + 8 * static_cast<std::size_t>(run.index);
  float* o = out + 3 * static_cast<std::size_t>(run.first);
  for (std::uint32_t i = 0; i < wide; ++i) {
    const std::size_t s = 3 * static_cast<std::size_t>(source[i]);
    const __m256 rests = _mm256_loadu_ps(r + 8 * i);
    const __m128 d = _mm_sub_ps(_mm_loadu_ps(out + s), _mm256_extractf128_ps(rests, 1));
    _mm_storeu_ps(o + 3 * i, _mm_add_ps(_mm256_castps256_ps128(rests), d));
  }
  for (std::uint32_t i = wide; i < run.count; ++i) {
    const std::size_t s = 3 * static_cast<std::size_t>(source[i]);
    for (std::size_t c = 0; c < 3; ++c)
      o[3 * i + c] = r[8 * i + c] + (out[s + c] - r[8 * i + 4 + c]);
  }
}

FACERELAY_AVX2 void apply_avx2(const KernelView& k, const float* m, float* out) {
  compute_slices_avx2(k, m, out);
  for (std::size_t r = 0; r < k.run_count; ++r) {
    const CompiledWeights::Run& run = k.runs[r];
    switch (run.kind) {
      case CompiledWeights::RunKind::compute:
        break;
      case CompiledWeights::RunKind::constant:
        constant_run_avx2(k, run, m, out);
        break;
      case CompiledWeights::RunKind::copy:
        copy_run_avx2(k, run, out);
        break;
    }
  }
}
#endif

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
