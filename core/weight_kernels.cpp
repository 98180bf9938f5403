#include "core/weight_kernels.h"

#include <cstring>

namespace facerelay::weight_kernels {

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

}  // namespace facerelay::weight_kernels
