// The C3D file's encoding, shared by its reader (c3d.cpp) and writer (c3d_writer.cpp):
// block size, parameter types, and 16- and 32-bit values in each processor's byte order
// and float format. Internal to core.
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>
#include <string>

#include "core/c3d.h"

// Layout (C3D.org, "The C3D File Format User Guide"): the file is a sequence of 512-byte
// blocks, numbered from 1. Block 1 is the header (16-bit words); the parameter section
// starts at the block named by the header's first byte, its four-byte preamble holding
// the number of parameter blocks and the processor type; the data section starts at
// POINT:DATA_START. Every multi-byte value is in the processor's byte order and float
// format: Intel little-endian IEEE, MIPS big-endian IEEE, DEC little-endian 16-bit
// words with VAX F-floating reals.

namespace facerelay::c3d_encoding {

inline constexpr std::size_t kBlockSize = 512;
inline constexpr std::uint8_t kKey = 0x50;
inline constexpr int kParameterTypeChar = -1;
inline constexpr int kParameterTypeByte = 1;
inline constexpr int kParameterTypeInt16 = 2;
inline constexpr int kParameterTypeFloat = 4;
/// Largest payload a parameter may carry: its "offset to next item" is a signed 16-bit
/// count that covers the payload and a few bytes of item header.
inline constexpr std::size_t kMaxParameterBytes = 32000;

inline std::string hex_byte(unsigned v) {
  static const char* digits = "0123456789abcdef";
  std::string s = "0x";
  s += digits[(v >> 4) & 0xf];
  s += digits[v & 0xf];
  return s;
}

inline bool is_known_processor(unsigned byte) { return byte >= 84 && byte <= 86; }

// --- Scalars in the processor's encoding -------------------------------------------

inline std::uint16_t load_u16(const std::uint8_t* p, C3dProcessor proc) {
  if (proc == C3dProcessor::Mips) return static_cast<std::uint16_t>((p[0] << 8) | p[1]);
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}

inline std::int16_t load_i16(const std::uint8_t* p, C3dProcessor proc) {
  return static_cast<std::int16_t>(load_u16(p, proc));
}

inline void store_u16(std::uint8_t* p, std::uint16_t v, C3dProcessor proc) {
  if (proc == C3dProcessor::Mips) {
    p[0] = static_cast<std::uint8_t>(v >> 8);
    p[1] = static_cast<std::uint8_t>(v & 0xff);
  } else {
    p[0] = static_cast<std::uint8_t>(v & 0xff);
    p[1] = static_cast<std::uint8_t>(v >> 8);
  }
}

inline void store_i16(std::uint8_t* p, std::int16_t v, C3dProcessor proc) {
  store_u16(p, static_cast<std::uint16_t>(v), proc);
}

/// A VAX F-floating value, given its 32 bits arranged like an IEEE single (sign, 8-bit
/// exponent, 23-bit fraction): value = (1 + f / 2^23) * 2^(e - 129), zero when e = 0.
/// This is the IEEE value of the same bits divided by 4, but computed without IEEE's
/// infinities (VAX e = 255 is an ordinary number).
inline double vax_value(std::uint32_t bits) {
  const unsigned e = (bits >> 23) & 0xffu;
  if (e == 0) return 0.0;  // zero (sign 0) or a reserved operand (sign 1): read as zero
  const double fraction = static_cast<double>(bits & 0x7fffffu) / 8388608.0;
  const double magnitude = std::ldexp(1.0 + fraction, static_cast<int>(e) - 129);
  return (bits >> 31) != 0 ? -magnitude : magnitude;
}

/// The VAX F-floating bits (IEEE-like arrangement) of `v`, or nullopt when |v| is too
/// large (>= 2^127). Values below VAX's smallest normal, 2^-128, become zero.
inline std::optional<std::uint32_t> vax_bits(float v) {
  if (v == 0.0f || !std::isfinite(v)) {
    if (v == 0.0f) return 0u;
    return std::nullopt;
  }
  int k = 0;
  const double m = std::frexp(std::fabs(static_cast<double>(v)), &k);  // v = m * 2^k
  const int e = k + 128;
  if (e > 255) return std::nullopt;
  if (e < 1) return 0u;
  const auto fraction = static_cast<std::uint32_t>((2.0 * m - 1.0) * 8388608.0);
  const std::uint32_t sign = v < 0.0f ? 0x80000000u : 0u;
  return sign | (static_cast<std::uint32_t>(e) << 23) | fraction;
}

inline double load_f32(const std::uint8_t* p, C3dProcessor proc) {
  switch (proc) {
    case C3dProcessor::Intel:
      return std::bit_cast<float>(static_cast<std::uint32_t>(
          p[0] | (p[1] << 8) | (p[2] << 16) | (static_cast<std::uint32_t>(p[3]) << 24)));
    case C3dProcessor::Mips:
      return std::bit_cast<float>(static_cast<std::uint32_t>(
          (static_cast<std::uint32_t>(p[0]) << 24) | (p[1] << 16) | (p[2] << 8) | p[3]));
    case C3dProcessor::Dec:
      // The high 16-bit word comes first; each word is little-endian.
      return vax_value(static_cast<std::uint32_t>(p[2] | (p[3] << 8) | (p[0] << 16) |
                                                  (static_cast<std::uint32_t>(p[1]) << 24)));
  }
  return 0.0;
}

/// Stores `v` as a 32-bit real; false when the processor's format cannot hold it.
inline bool store_f32(std::uint8_t* p, float v, C3dProcessor proc) {
  std::uint32_t bits = 0;
  switch (proc) {
    case C3dProcessor::Intel:
    case C3dProcessor::Mips:
      if (!std::isfinite(v)) return false;
      bits = std::bit_cast<std::uint32_t>(v);
      break;
    case C3dProcessor::Dec: {
      const auto vax = vax_bits(v);
      if (!vax) return false;
      bits = *vax;
      break;
    }
  }
  if (proc == C3dProcessor::Intel) {
    for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(bits >> (8 * i));
  } else if (proc == C3dProcessor::Mips) {
    for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(bits >> (8 * (3 - i)));
  } else {
    p[0] = static_cast<std::uint8_t>(bits >> 16);
    p[1] = static_cast<std::uint8_t>(bits >> 24);
    p[2] = static_cast<std::uint8_t>(bits);
    p[3] = static_cast<std::uint8_t>(bits >> 8);
  }
  return true;
}

}  // namespace facerelay::c3d_encoding
