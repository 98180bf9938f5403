#include "core/weight_matrix.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <string>
#include <utility>

#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define FACERELAY_HAS_AVX2_PATH 1
#else
#define FACERELAY_HAS_AVX2_PATH 0
#endif

#include "core/errors.h"

namespace facerelay {
namespace {

constexpr std::uint32_t kLanes = 8;        // vertices per compute slice
constexpr std::uint32_t kShortestRun = 8;  // shorter constant/copy runs become compute

/// Raw pointers into a CompiledWeights, for the kernels below.
struct KernelView {
  std::uint32_t rows;
  const float* rest;
  const CompiledWeights::Run* runs;
  std::size_t run_count;
  std::size_t slice_count;
  const std::uint32_t* slice_first;
  const std::uint8_t* slice_lanes;
  const std::uint32_t* slice_begin;
  const std::uint16_t* slice_key;
  const float* slice_weight;
  const std::uint32_t* copy_source;
};

// ---- Portable path: plain loops over the 8 lanes (GCC vectorises them to SSE2). ----

void compute_slices_generic(const KernelView& k, const float* m, float* out) {
  for (std::size_t s = 0; s < k.slice_count; ++s) {
    float ax[kLanes] = {}, ay[kLanes] = {}, az[kLanes] = {};
    for (std::uint32_t j = k.slice_begin[s]; j < k.slice_begin[s + 1]; ++j) {
      const float* w = k.slice_weight + kLanes * j;
      const float* mk = m + 3 * static_cast<std::uint32_t>(k.slice_key[j]);
      const float mx = mk[0], my = mk[1], mz = mk[2];
      for (std::uint32_t l = 0; l < kLanes; ++l) {
        ax[l] += w[l] * mx;
        ay[l] += w[l] * my;
        az[l] += w[l] * mz;
      }
    }
    const std::size_t v = k.slice_first[s];
    for (std::uint32_t l = 0; l < k.slice_lanes[s]; ++l) {
      out[3 * (v + l) + 0] = k.rest[3 * (v + l) + 0] + ax[l];
      out[3 * (v + l) + 1] = k.rest[3 * (v + l) + 1] + ay[l];
      out[3 * (v + l) + 2] = k.rest[3 * (v + l) + 2] + az[l];
    }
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
    for (std::size_t c = 0; c < 3; ++c)
      out[3 * v + c] = k.rest[3 * v + c] + (out[3 * s + c] - k.rest[3 * s + c]);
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
// The compute slices come first, then the constant runs, then the copies (whose sources
// are never copies). A copy loads and stores 16 bytes per vertex (its x y z and the next
// vertex's x: stored, it is overwritten when that vertex, the next of the same run, is
// written); only a run's last vertex is stored with 12 bytes. Full compute slices and constant
// blocks store exactly their 24 floats.

#define FACERELAY_AVX2 __attribute__((target("avx2,fma")))

/// x0…x7, y0…y7, z0…z7 → x0 y0 z0 x1 … z7 in three vectors (3 permutes, 6 blends).
FACERELAY_AVX2 inline void interleave_xyz(__m256 x, __m256 y, __m256 z, __m256& o0, __m256& o1,
                                          __m256& o2) {
  const __m256 xp = _mm256_permutevar8x32_ps(x, _mm256_setr_epi32(0, 3, 6, 1, 4, 7, 2, 5));
  const __m256 yp = _mm256_permutevar8x32_ps(y, _mm256_setr_epi32(5, 0, 3, 6, 1, 4, 7, 2));
  const __m256 zp = _mm256_permutevar8x32_ps(z, _mm256_setr_epi32(2, 5, 0, 3, 6, 1, 4, 7));
  // Lanes 0, 3, 6 from the first, 1, 4, 7 (0x92) from the second, 2, 5 (0x24) the third.
  o0 = _mm256_blend_ps(_mm256_blend_ps(xp, yp, 0x92), zp, 0x24);
  o1 = _mm256_blend_ps(_mm256_blend_ps(zp, xp, 0x92), yp, 0x24);
  o2 = _mm256_blend_ps(_mm256_blend_ps(yp, zp, 0x92), xp, 0x24);
}

FACERELAY_AVX2 void compute_slices_avx2(const KernelView& k, const float* m, float* out) {
  const __m256 zero = _mm256_setzero_ps();
  for (std::size_t s = 0; s < k.slice_count; ++s) {
    // Two keys per step into two sets of accumulators: six independent FMA chains.
    const std::uint32_t b = k.slice_begin[s], e = k.slice_begin[s + 1];
    const std::uint16_t* key = k.slice_key + b;
    const float* w = k.slice_weight + kLanes * b;
    const std::uint32_t n = e - b;
    __m256 ax = zero, ay = zero, az = zero, bx = zero, by = zero, bz = zero;
    std::uint32_t j = 0;
    for (; j + 2 <= n; j += 2) {
      const __m256 w0 = _mm256_loadu_ps(w + kLanes * j);
      const __m256 w1 = _mm256_loadu_ps(w + kLanes * (j + 1));
      const float* m0 = m + 3 * static_cast<std::uint32_t>(key[j]);
      const float* m1 = m + 3 * static_cast<std::uint32_t>(key[j + 1]);
      ax = _mm256_fmadd_ps(w0, _mm256_broadcast_ss(m0 + 0), ax);
      ay = _mm256_fmadd_ps(w0, _mm256_broadcast_ss(m0 + 1), ay);
      az = _mm256_fmadd_ps(w0, _mm256_broadcast_ss(m0 + 2), az);
      bx = _mm256_fmadd_ps(w1, _mm256_broadcast_ss(m1 + 0), bx);
      by = _mm256_fmadd_ps(w1, _mm256_broadcast_ss(m1 + 1), by);
      bz = _mm256_fmadd_ps(w1, _mm256_broadcast_ss(m1 + 2), bz);
    }
    if (j < n) {
      const __m256 w0 = _mm256_loadu_ps(w + kLanes * j);
      const float* m0 = m + 3 * static_cast<std::uint32_t>(key[j]);
      ax = _mm256_fmadd_ps(w0, _mm256_broadcast_ss(m0 + 0), ax);
      ay = _mm256_fmadd_ps(w0, _mm256_broadcast_ss(m0 + 1), ay);
      az = _mm256_fmadd_ps(w0, _mm256_broadcast_ss(m0 + 2), az);
    }
    ax = _mm256_add_ps(ax, bx);
    ay = _mm256_add_ps(ay, by);
    az = _mm256_add_ps(az, bz);
    const std::size_t v = k.slice_first[s];
    const std::uint32_t lanes = k.slice_lanes[s];
    if (lanes == kLanes) {
      __m256 o0, o1, o2;
      interleave_xyz(ax, ay, az, o0, o1, o2);
      const float* r = k.rest + 3 * v;
      float* o = out + 3 * v;
      _mm256_storeu_ps(o + 0, _mm256_add_ps(_mm256_loadu_ps(r + 0), o0));
      _mm256_storeu_ps(o + 8, _mm256_add_ps(_mm256_loadu_ps(r + 8), o1));
      _mm256_storeu_ps(o + 16, _mm256_add_ps(_mm256_loadu_ps(r + 16), o2));
    } else {
      alignas(32) float tx[kLanes], ty[kLanes], tz[kLanes];
      _mm256_store_ps(tx, ax);
      _mm256_store_ps(ty, ay);
      _mm256_store_ps(tz, az);
      for (std::uint32_t l = 0; l < lanes; ++l) {
        out[3 * (v + l) + 0] = k.rest[3 * (v + l) + 0] + tx[l];
        out[3 * (v + l) + 1] = k.rest[3 * (v + l) + 1] + ty[l];
        out[3 * (v + l) + 2] = k.rest[3 * (v + l) + 2] + tz[l];
      }
    }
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
  const std::uint32_t* source = k.copy_source + run.index;
  const float* r = k.rest + 3 * static_cast<std::size_t>(run.first);
  float* o = out + 3 * static_cast<std::size_t>(run.first);
  for (std::uint32_t i = 0; i < wide; ++i) {
    const std::size_t s = 3 * static_cast<std::size_t>(source[i]);
    const __m128 d = _mm_sub_ps(_mm_loadu_ps(out + s), _mm_loadu_ps(k.rest + s));
    _mm_storeu_ps(o + 3 * i, _mm_add_ps(_mm_loadu_ps(r + 3 * i), d));
  }
  for (std::uint32_t i = wide; i < run.count; ++i) {
    const std::size_t s = 3 * static_cast<std::size_t>(source[i]);
    for (std::size_t c = 0; c < 3; ++c) o[3 * i + c] = r[3 * i + c] + (out[s + c] - k.rest[s + c]);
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

bool cpu_has_avx2_fma() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
#else
bool cpu_has_avx2_fma() { return false; }
#endif

/// A row's entries as (key, weight bits), for finding equal rows.
using RowKey = std::vector<std::pair<std::uint16_t, std::uint32_t>>;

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

  struct Slice {
    std::uint32_t first;
    std::uint32_t lanes;
    std::vector<std::uint16_t> keys;
  };
  std::vector<Slice> slices;
  slice_begin_.push_back(0);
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
  // Slices in order of key count (then vertex), so the key loop's trip count repeats
  // and its exit branch predicts; each writes its own 8 vertices, so order is free.
  std::stable_sort(slices.begin(), slices.end(),
                   [](const Slice& a, const Slice& b) { return a.keys.size() < b.keys.size(); });
  for (const Slice& slice : slices) {
    const std::size_t base = slice_key_.size();
    slice_first_.push_back(slice.first);
    slice_lanes_.push_back(static_cast<std::uint8_t>(slice.lanes));
    slice_key_.insert(slice_key_.end(), slice.keys.begin(), slice.keys.end());
    slice_weight_.resize(kLanes * slice_key_.size(), 0.0f);
    for (std::uint32_t l = 0; l < slice.lanes; ++l) {
      const std::uint32_t row = slice.first + l;
      for (std::uint32_t i = W.row_offsets[row]; i < W.row_offsets[row + 1]; ++i) {
        const auto at = std::lower_bound(slice.keys.begin(), slice.keys.end(), W.key[i]);
        const std::size_t j = base + static_cast<std::size_t>(at - slice.keys.begin());
        slice_weight_[kLanes * j + l] += W.weight[i];
      }
    }
    slice_begin_.push_back(static_cast<std::uint32_t>(slice_key_.size()));
  }
  rest_.push_back(0.0f);  // a copy's 16-byte load of the last vertex's rest stays in bounds
}

void CompiledWeights::apply(std::span<const float> motion, std::span<float> out) const {
  const KernelView k{rows_,
                     rest_.data(),
                     runs_.data(),
                     runs_.size(),
                     slice_first_.size(),
                     slice_first_.data(),
                     slice_lanes_.data(),
                     slice_begin_.data(),
                     slice_key_.data(),
                     slice_weight_.data(),
                     copy_source_.data()};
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
  s.slices = static_cast<std::uint32_t>(slice_begin_.size() - 1);
  s.slice_keys = static_cast<std::uint32_t>(slice_key_.size());
  s.runs = static_cast<std::uint32_t>(runs_.size());
  return s;
}

std::size_t CompiledWeights::touched_bytes() const {
  const Stats s = stats();
  const std::size_t vertex = 3 * sizeof(float);
  return runs_.size() * sizeof(Run) + slice_begin_.size() * sizeof(std::uint32_t) +
         slice_first_.size() * sizeof(std::uint32_t) + slice_lanes_.size() +
         slice_key_.size() * sizeof(std::uint16_t) + slice_weight_.size() * sizeof(float) +
         copy_source_.size() * sizeof(std::uint32_t) +
         (s.compute_vertices + s.constant_vertices) * vertex  // rest read
         + 3 * s.copy_vertices * vertex  // a copy reads its rest, its source's rest and output
         + cols_ * vertex                // motion read
         + static_cast<std::size_t>(rows_) * vertex;  // output written
}

}  // namespace facerelay
