#include "proto/wire/vertex_encoding.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace facerelay::wire {

namespace {

constexpr double kInt16Max = 32767.0;

void check_sizes(const char* function, std::size_t coordinates, std::size_t payload,
                 std::size_t expected_payload) {
  if (coordinates % 3 != 0) {
    throw std::invalid_argument(std::string(function) + ": " + std::to_string(coordinates) +
                                " coordinates is not a multiple of 3");
  }
  if (payload != expected_payload) {
    throw std::invalid_argument(std::string(function) + ": payload of " + std::to_string(payload) +
                                " bytes for " + std::to_string(coordinates / 3) +
                                " vertices, expected " + std::to_string(expected_payload));
  }
}

void check_rest(const char* function, std::size_t coordinates, std::size_t rest) {
  if (rest != coordinates) {
    throw std::invalid_argument(std::string(function) + ": " + std::to_string(rest) +
                                " rest coordinates for " + std::to_string(coordinates) +
                                " positions");
  }
}

// Little-endian stores and loads; on a little-endian host they compile to plain moves.
void store_u32(std::byte* out, std::uint32_t value) {
  for (int i = 0; i < 4; ++i) out[i] = static_cast<std::byte>(value >> (8 * i));
}

std::uint32_t load_u32(const std::byte* in) {
  std::uint32_t value = 0;
  for (int i = 0; i < 4; ++i) value |= std::to_integer<std::uint32_t>(in[i]) << (8 * i);
  return value;
}

void store_i16(std::byte* out, std::int16_t value) {
  const auto bits = static_cast<std::uint16_t>(value);
  out[0] = static_cast<std::byte>(bits);
  out[1] = static_cast<std::byte>(bits >> 8);
}

std::int16_t load_i16(const std::byte* in) {
  const auto bits = static_cast<std::uint16_t>(std::to_integer<std::uint16_t>(in[0]) |
                                               (std::to_integer<std::uint16_t>(in[1]) << 8));
  return static_cast<std::int16_t>(bits);
}

// The delta-int16 kernels: one pass for the largest delta, one to quantize, one to
// decode. On x86-64 they run on SSE2 (part of the base instruction set), four floats or
// two doubles at a time; elsewhere, and for the last coordinates, a scalar loop with the
// same arithmetic, so both give the same bytes.

// Round to nearest, ties to even, as std::nearbyint in the default rounding mode, but
// inline: adding and subtracting 1.5 · 2^52 leaves x rounded to an integer for
// |x| < 2^51 (here |x| <= 32767 + 1). The SSE2 path's cvtpd2dq rounds the same way.
std::int16_t quantize(float position, float rest, double inverse) {
  constexpr double kRound = 6755399441055744.0;  // 1.5 · 2^52
  const double delta = static_cast<double>(position) - static_cast<double>(rest);
  const double q = std::min(std::max((delta * inverse + kRound) - kRound, -kInt16Max), kInt16Max);
  return static_cast<std::int16_t>(static_cast<int>(q));
}

float dequantize(std::int16_t q, float rest, double scale) {
  return static_cast<float>(static_cast<double>(rest) + scale * static_cast<double>(q));
}

/// max |fl(p − r)| over the frame, and whether every difference is finite.
struct LargestDelta {
  float max = 0.0f;
  bool is_finite = true;
};

LargestDelta largest_delta(std::span<const float> positions, std::span<const float> rest) {
  const std::size_t n = positions.size();
  std::size_t i = 0;
  float max = 0.0f;
  float poison = 0.0f;  // stays 0 unless a difference is infinite or NaN (x · 0 is NaN)
#if defined(__SSE2__)
  __m128 vmax = _mm_setzero_ps();
  __m128 vpoison = _mm_setzero_ps();
  const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7FFFFFFF));
  const __m128 zero = _mm_setzero_ps();
  for (; i + 4 <= n; i += 4) {
    const __m128 d = _mm_sub_ps(_mm_loadu_ps(&positions[i]), _mm_loadu_ps(&rest[i]));
    vpoison = _mm_add_ps(vpoison, _mm_mul_ps(d, zero));
    vmax = _mm_max_ps(vmax, _mm_and_ps(d, abs_mask));
  }
  alignas(16) float lanes[4];
  _mm_store_ps(lanes, vmax);
  for (const float lane : lanes) max = std::max(max, lane);
  _mm_store_ps(lanes, vpoison);
  for (const float lane : lanes) poison += lane;
#endif
  for (; i < n; ++i) {
    const float d = positions[i] - rest[i];
    poison += d * 0.0f;
    max = std::max(max, std::abs(d));
  }
  return {max, poison == 0.0f};
}

void quantize_all(std::span<const float> positions, std::span<const float> rest, double inverse,
                  std::span<std::byte> payload) {
  const std::size_t n = positions.size();
  std::size_t i = 0;
#if defined(__SSE2__)
  // Little-endian int16 lanes: the wire's byte order.
  const __m128d vinverse = _mm_set1_pd(inverse);
  const auto quantize2 = [&](__m128 p, __m128 r) {  // the low two lanes
    const __m128d d = _mm_sub_pd(_mm_cvtps_pd(p), _mm_cvtps_pd(r));
    return _mm_cvtpd_epi32(_mm_mul_pd(d, vinverse));  // two int32 in the low half
  };
  const auto quantize4 = [&](std::size_t at) {
    const __m128 p = _mm_loadu_ps(&positions[at]);
    const __m128 r = _mm_loadu_ps(&rest[at]);
    const __m128i low = quantize2(p, r);
    const __m128i high = quantize2(_mm_movehl_ps(p, p), _mm_movehl_ps(r, r));
    return _mm_unpacklo_epi64(low, high);
  };
  for (; i + 8 <= n; i += 8) {
    // |q| <= 32767 by the choice of the scale: the saturating pack never saturates.
    const __m128i q = _mm_packs_epi32(quantize4(i), quantize4(i + 4));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(payload.data() + 2 * i), q);
  }
#endif
  for (; i < n; ++i) store_i16(payload.data() + 2 * i, quantize(positions[i], rest[i], inverse));
}

void dequantize_all(std::span<const std::byte> payload, double scale, std::span<const float> rest,
                    std::span<float> positions) {
  const std::size_t n = positions.size();
  std::size_t i = 0;
#if defined(__SSE2__)
  const __m128d vscale = _mm_set1_pd(scale);
  const auto dequantize2 = [&](__m128i q, __m128 r) {  // the low two lanes of each
    return _mm_cvtpd_ps(_mm_add_pd(_mm_cvtps_pd(r), _mm_mul_pd(vscale, _mm_cvtepi32_pd(q))));
  };
  for (; i + 8 <= n; i += 8) {
    const __m128i q16 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(payload.data() + 2 * i));
    // Sign-extend the eight int16 to int32: each into the high half of a lane, shifted down.
    const __m128i q_low = _mm_srai_epi32(_mm_unpacklo_epi16(q16, q16), 16);
    const __m128i q_high = _mm_srai_epi32(_mm_unpackhi_epi16(q16, q16), 16);
    for (const auto& [q, at] : {std::pair{q_low, i}, std::pair{q_high, i + 4}}) {
      const __m128 r = _mm_loadu_ps(&rest[at]);
      const __m128 low = dequantize2(q, r);
      const __m128 high = dequantize2(_mm_unpackhi_epi64(q, q), _mm_movehl_ps(r, r));
      _mm_storeu_ps(&positions[at], _mm_movelh_ps(low, high));
    }
  }
#endif
  for (; i < n; ++i) positions[i] = dequantize(load_i16(payload.data() + 2 * i), rest[i], scale);
}

}  // namespace

void encode_float32(std::span<const float> positions, std::span<std::byte> payload) {
  check_sizes("encode_float32", positions.size(), payload.size(),
              float32_payload_size(positions.size() / 3));
  if constexpr (std::endian::native == std::endian::little) {
    // An empty span may have a null data(), which memcpy must not be given even for 0 bytes.
    if (!payload.empty()) std::memcpy(payload.data(), positions.data(), payload.size());
  } else {
    for (std::size_t i = 0; i < positions.size(); ++i) {
      store_u32(payload.data() + 4 * i, std::bit_cast<std::uint32_t>(positions[i]));
    }
  }
}

void decode_float32(std::span<const std::byte> payload, std::span<float> positions) {
  check_sizes("decode_float32", positions.size(), payload.size(),
              float32_payload_size(positions.size() / 3));
  if constexpr (std::endian::native == std::endian::little) {
    if (!payload.empty()) std::memcpy(positions.data(), payload.data(), payload.size());
  } else {
    for (std::size_t i = 0; i < positions.size(); ++i) {
      positions[i] = std::bit_cast<float>(load_u32(payload.data() + 4 * i));
    }
  }
}

DeltaInt16Encoding encode_delta_int16(std::span<const float> positions, std::span<const float> rest,
                                      std::span<std::byte> payload) {
  check_rest("encode_delta_int16", positions.size(), rest.size());
  check_sizes("encode_delta_int16", positions.size(), payload.size(),
              delta_int16_payload_size(positions.size() / 3));

  DeltaInt16Encoding result;
  // The largest difference D is found in float: fl(p − r) is within a relative 2^-24 of
  // the exact p − r, so D ≤ D_f · (1 + 2^-23) bounds the true one (the product is exact in
  // double). A difference too large for float (|p − r| ≥ 2^128) is not finite either: such a
  // frame goes out as float32.
  const LargestDelta largest = largest_delta(positions, rest);
  result.is_finite = largest.is_finite;
  result.max_delta = largest.max;
  if (!result.is_finite || largest.max == 0.0f) {
    // Quantizing against an unknown scale is meaningless; zeros keep the payload
    // deterministic. A frame equal to the rest pose is all zeros with scale 0.
    std::fill(payload.begin(), payload.end(), std::byte{0});
    return result;
  }
  const double max_delta = static_cast<double>(largest.max) * (1.0 + 0x1p-23);

  // s = D / 32767, rounded to float and nudged up until D / s <= 32767, so that
  // q = round(d / s), with d = p − r exact in double, never leaves [-32767, 32767] and
  // |d − s q| <= s / 2 holds with the very s the decoder multiplies by.
  float scale = static_cast<float>(max_delta / kInt16Max);
  while (scale == 0.0f || max_delta / static_cast<double>(scale) > kInt16Max) {
    scale = std::nextafter(scale, std::numeric_limits<float>::infinity());
  }
  quantize_all(positions, rest, 1.0 / static_cast<double>(scale), payload);
  result.scale = scale;
  result.error_bound = scale / 2.0f;
  return result;
}

void decode_delta_int16(std::span<const std::byte> payload, float scale,
                        std::span<const float> rest, std::span<float> positions) {
  check_rest("decode_delta_int16", positions.size(), rest.size());
  check_sizes("decode_delta_int16", positions.size(), payload.size(),
              delta_int16_payload_size(positions.size() / 3));
  // r + s q in double, rounded to float once: the decoded error is the quantization
  // error plus half an ulp, not plus the roundings of a float multiply and add.
  dequantize_all(payload, static_cast<double>(scale), rest, positions);
}

}  // namespace facerelay::wire
