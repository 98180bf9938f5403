#include "proto/wire/vertex_encoding.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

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
  // Differences in double are exact for float inputs of similar magnitude and never
  // overflow, so the largest one is the true D. `poison` stays 0 unless a difference is
  // infinite or NaN (x · 0 is NaN for those): one branch-free pass the compiler vectorizes.
  double max_delta = 0.0;
  double poison = 0.0;
  for (std::size_t i = 0; i < positions.size(); ++i) {
    const double delta = static_cast<double>(positions[i]) - static_cast<double>(rest[i]);
    poison += delta * 0.0;
    max_delta = std::max(max_delta, std::abs(delta));
  }
  result.is_finite = poison == 0.0;
  result.max_delta = static_cast<float>(max_delta);
  if (!result.is_finite) {
    // Quantizing against an unknown scale is meaningless; zeros keep the payload
    // deterministic.
    std::fill(payload.begin(), payload.end(), std::byte{0});
    return result;
  }
  if (max_delta == 0.0) {
    std::fill(payload.begin(), payload.end(), std::byte{0});
    return result;
  }

  // s = D / 32767, rounded to float and nudged up until D / s <= 32767, so that
  // q = round(d / s) never leaves [-32767, 32767] and |d − s q| <= s / 2 holds with the
  // very s the decoder multiplies by.
  float scale = static_cast<float>(max_delta / kInt16Max);
  while (scale == 0.0f || max_delta / static_cast<double>(scale) > kInt16Max) {
    scale = std::nextafter(scale, std::numeric_limits<float>::infinity());
  }
  const double inverse = 1.0 / static_cast<double>(scale);
  // Round to nearest, ties to even, as std::nearbyint in the default rounding mode, but
  // inline and vectorizable: adding and subtracting 1.5 · 2^52 leaves x rounded to an
  // integer for |x| < 2^51 (here |x| <= 32767 + 1).
  constexpr double kRound = 6755399441055744.0;  // 1.5 · 2^52
  for (std::size_t i = 0; i < positions.size(); ++i) {
    const double delta = static_cast<double>(positions[i]) - static_cast<double>(rest[i]);
    const double q = std::min(std::max((delta * inverse + kRound) - kRound, -kInt16Max), kInt16Max);
    store_i16(payload.data() + 2 * i, static_cast<std::int16_t>(static_cast<int>(q)));
  }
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
  const auto s = static_cast<double>(scale);
  for (std::size_t i = 0; i < positions.size(); ++i) {
    const double q = load_i16(payload.data() + 2 * i);
    positions[i] = static_cast<float>(static_cast<double>(rest[i]) + s * q);
  }
}

}  // namespace facerelay::wire
