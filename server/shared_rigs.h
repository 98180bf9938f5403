#pragma once
// The rigs the daemon holds, once per content: the same rig file registered several times
// (one character driven by several actors, a rig re-registered under another name, the
// registry restored at start) is read, checked and compiled once, and every RemapStage of
// it shares the read-only result (the rig, its CompiledWeights, its curve drive). Files
// are told apart by the SHA-256 of their bytes, so two files that differ in one byte are
// two rigs. An entry lives as long as a stage uses it.

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "core/compiled_rig.h"
#include "core/curve_drive.h"

namespace facerelay::server {

/// What every stage of one rig file reads and none writes.
struct SharedRig {
  std::shared_ptr<const CompiledRig> compiled;
  std::optional<CurveDrive> curves;  ///< none: the rig cannot be driven by curves
};

class SharedRigs {
 public:
  using Digest = std::array<std::uint8_t, 32>;

  /// The rig in the file at `path`: the one already held when a stage still uses a rig of
  /// the same bytes, else read (read_rig_bytes: checksummed, validated) and compiled.
  /// Thread-safe; the lock is not held while a file is read or compiled.
  /// \throw facerelay::IoError or InvalidInputError naming the file when it cannot be loaded.
  std::shared_ptr<const SharedRig> load(const std::filesystem::path& path);

  /// Rig files held now (some stage uses each).
  std::size_t size() const;
  /// Loads answered with a rig already held, since construction.
  std::uint64_t reused() const;

 private:
  mutable std::mutex mutex_;
  std::map<Digest, std::weak_ptr<const SharedRig>> held_;  ///< guarded by mutex_
  std::uint64_t reused_ = 0;                               ///< guarded by mutex_
};

/// SHA-256 of `bytes` (Nettle).
SharedRigs::Digest sha256(const std::string& bytes);

}  // namespace facerelay::server
