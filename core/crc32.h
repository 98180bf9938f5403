#pragma once
// CRC-32 (IEEE 802.3, the polynomial of zlib, PNG and gzip) for file checksums.

#include <cstddef>
#include <cstdint>
#include <span>

namespace facerelay {

/// CRC-32 with the reflected IEEE polynomial 0xEDB88320, initial value 0xFFFFFFFF and
/// final complement, table-driven (one 256-entry table, one byte per step). Continue a
/// running checksum by passing the previous result as `crc`:
/// `crc32(b, crc32(a)) == crc32(a ‖ b)`. crc32("123456789") is 0xCBF43926.
std::uint32_t crc32(std::span<const std::byte> bytes, std::uint32_t crc = 0);

}  // namespace facerelay
