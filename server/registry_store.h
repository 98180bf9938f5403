#pragma once
// The rig registry on disk: what facerelayd keeps in its state directory so that rigs,
// their ids and names, their source bindings and their calibrations survive a restart.
//
// Layout of the state directory:
//
//   registry.header        RegistryHeader: the next rig id (ids are never reused)
//   rigs/<id>.rig          the copy of rig <id>'s rig file (registered from a path or
//                          uploaded), so the registry never depends on the original path
//   rigs/<id>.record       RigRecord: id, name, rig file, origin, bound source, calibration
//
// Every file is written with core's write_file_atomically (core/atomic_file.h): the bytes
// go to a temporary file in the same folder (its name ends in `.tmp`), which is fsynced
// and renamed over the target, and the folder is fsynced. A crash therefore leaves either
// the old file or the new one, plus perhaps a stray `.tmp` file, which `load` ignores and
// removes.
//
// A record file is framed as: "FRST" · uint32 version (1) · uint32 payload size P ·
// uint32 CRC-32 of the payload (core/crc32.h) · P bytes of the serialized message, the
// integers little-endian. A record whose frame or message does not check out is reported
// (spdlog error naming the file and the reason) and skipped whole; the rest still loads.
// The rig files carry their own checksum (core/rig_file.h); they are checked when the
// daemon loads them.

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "core/atomic_file.h"
#include "proto/state.pb.h"

namespace facerelay::server {

/// What `RegistryStore::load` found.
struct StoredRegistry {
  /// The id the next registered rig gets: the header's, or one past the highest record's
  /// id when that is higher (or the header is missing). At least 1.
  std::uint32_t next_rig_id = 1;
  /// The records that checked out, by increasing rig id; each one's rig file exists.
  std::vector<state::v1::RigRecord> rigs;
  /// One line per file that was skipped ("rigs/3.record: checksum mismatch").
  std::vector<std::string> skipped;
};

/// Frames `message` as a record file (magic, version, size, CRC-32, payload).
std::string framed_record(const google::protobuf::MessageLite& message);

/// Parses a record file's bytes into `message`.
/// \return empty on success, else why the bytes are not a record ("truncated: 40 of 56
///         bytes", "checksum mismatch", "bad magic").
std::string parse_framed_record(std::string_view bytes, google::protobuf::MessageLite& message);

/// The registry's files in one state directory. Thread-safe: every function touches only
/// the files it names, and writes are atomic; callers serialize writes of the same rig.
class RegistryStore {
 public:
  /// Creates `directory` and its rigs/ folder when missing.
  /// \throw facerelay::IoError naming the directory when it cannot be created.
  explicit RegistryStore(std::filesystem::path directory);

  const std::filesystem::path& directory() const { return directory_; }

  /// Where rig `rig_id`'s rig file is kept: `<directory>/rigs/<rig_id>.rig`.
  std::filesystem::path rig_file_path(std::uint32_t rig_id) const;

  /// Stores `bytes` as rig `rig_id`'s rig file, atomically. \throw facerelay::IoError
  void store_rig_file(std::uint32_t rig_id, std::string_view bytes) const;

  /// Copies the file at `from` as rig `rig_id`'s rig file, atomically.
  /// \throw facerelay::IoError naming `from` when it cannot be read, or the target.
  void copy_rig_file(std::uint32_t rig_id, const std::filesystem::path& from) const;

  /// Writes `record` as `rigs/<record.rig_id()>.record`, atomically. \throw facerelay::IoError
  void save(const state::v1::RigRecord& record) const;

  /// Writes the registry header, atomically. \throw facerelay::IoError
  void save(const state::v1::RegistryHeader& header) const;

  /// Removes rig `rig_id`'s record, then its rig file (a missing file is no error).
  /// \throw facerelay::IoError when a file exists but cannot be removed.
  void remove(std::uint32_t rig_id) const;

  /// Reads the registry. Never throws for a bad file: a record that is unreadable,
  /// truncated, corrupt, names another id than its file name, or whose rig file is
  /// missing is logged with spdlog::error (file and reason), listed in `skipped` and left
  /// out; stray temporary files are removed, and so is a `rigs/<id>.rig` without a
  /// `rigs/<id>.record` (left by a registration killed before its record was saved).
  StoredRegistry load() const;

 private:
  std::filesystem::path directory_;
  std::filesystem::path rigs_directory_;
};

}  // namespace facerelay::server
