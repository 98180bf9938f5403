#pragma once
// The little-endian arrays of `GetRigMeshResult` (proto/facerelay.proto): rest positions,
// normals and corner UVs as float32, triangles as uint32, 4 bytes per value, no header.
// Written by the daemon, read by the clients; pure functions, no sockets.

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace facerelay::wire {

/// `values` as little-endian float32 bytes, bit for bit: 4 × values.size() bytes.
std::string float32_bytes(std::span<const float> values);

/// `values` as little-endian uint32 bytes: 4 × values.size() bytes.
std::string uint32_bytes(std::span<const std::uint32_t> values);

/// The float32 values of `bytes`, bit for bit.
/// \throw std::invalid_argument naming `what` when bytes.size() is not a multiple of 4.
std::vector<float> float32_values(std::string_view bytes, const char* what);

/// The uint32 values of `bytes`.
/// \throw std::invalid_argument naming `what` when bytes.size() is not a multiple of 4.
std::vector<std::uint32_t> uint32_values(std::string_view bytes, const char* what);

}  // namespace facerelay::wire
