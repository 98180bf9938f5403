#pragma once
// Helpers shared by the fuzz targets (tests/fuzz/fuzz_*.cpp): each target is one
// `LLVMFuzzerTestOneInput`, linked either with libFuzzer (clang, FACERELAY_BUILD_FUZZERS)
// or with replay_main.cpp (any compiler, the seed-corpus replay of the test suite).

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

namespace facerelay::fuzz {

/// The input as bytes.
inline std::string_view bytes_of(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

/// Splits an input into chunks, each preceded by its length as two little-endian bytes
/// (the seeds are written so), for targets fed a sequence of datagrams or reads. The last
/// chunk may be shorter than its length says (the input simply ends).
class Chunks {
 public:
  explicit Chunks(std::string_view input) : rest_(input) {}
  /// The next chunk, false once the input is used up.
  bool next(std::string_view& chunk) {
    if (rest_.size() < 2) return false;
    const std::size_t length =
        static_cast<unsigned char>(rest_[0]) |
        (static_cast<std::size_t>(static_cast<unsigned char>(rest_[1])) << 8);
    rest_.remove_prefix(2);
    chunk = rest_.substr(0, length);
    rest_.remove_prefix(chunk.size());
    return true;
  }

 private:
  std::string_view rest_;
};

/// Appends `chunk` to `out` as Chunks reads it (seeds). \pre chunk.size() < 65536
inline void append_chunk(std::string_view chunk, std::string& out) {
  out.push_back(static_cast<char>(chunk.size() & 0xff));
  out.push_back(static_cast<char>((chunk.size() >> 8) & 0xff));
  out.append(chunk);
}

/// The core readers take paths: the input is written to one file of this process's own
/// (in the temporary folder, named with the pid, rewritten for every input).
inline const std::filesystem::path& input_file(const std::string& extension,
                                               std::string_view bytes) {
  static const std::filesystem::path path =
      std::filesystem::temp_directory_path() /
      ("facerelay_fuzz_" + std::to_string(::getpid()) + extension);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return path;
}

}  // namespace facerelay::fuzz
