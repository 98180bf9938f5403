#pragma once
// Atomic file replacement: a reader of the file sees the old bytes or the new ones,
// never a part, and after a crash the file holds one or the other.
//
// The bytes go to a temporary file beside the target, `<name>.<pid>-<n>.tmp` in the same
// folder (so the rename cannot cross file systems), created with mode 0644 (less the
// umask). Committing flushes it to disk (fsync), renames it over the target and fsyncs
// the folder, so the rename itself is durable. A writer that stops before committing
// removes its temporary file; a crash may leave one behind, recognisable by its `.tmp`
// suffix (the daemon's state directory removes them when it loads). POSIX: open, write,
// pwrite, fsync, rename.

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>

namespace facerelay {

/// Writes `bytes` to `path` atomically (see the file comment): AtomicFile, write, commit.
/// \throw IoError "cannot write '<path>' atomically: <step>: <the system's reason>", the
///        step one of create, write, fsync, close, rename, fsync of the folder. The
///        temporary file is removed and `path` is left as it was, except after a failed
///        fsync of the folder: the new file is in place, but its rename may not survive a
///        crash.
void write_file_atomically(const std::filesystem::path& path, std::span<const std::byte> bytes);

/// The same for bytes held in a string.
void write_file_atomically(const std::filesystem::path& path, std::string_view bytes);

/// A file written in steps and put in place atomically by commit(): for a file written
/// as it is produced (a vertex cache, frame after frame) or patched before it is done (a
/// header whose counts are known at the end). Movable, not copyable.
class AtomicFile {
 public:
  /// Creates the temporary file beside `path`; the folder must exist.
  /// \throw IoError as write_file_atomically (step "create").
  explicit AtomicFile(std::filesystem::path path);
  /// Removes the temporary file unless commit() succeeded; `path` is left as it was.
  ~AtomicFile();
  AtomicFile(AtomicFile&& other) noexcept;
  AtomicFile& operator=(AtomicFile&& other) noexcept;
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  /// Appends `bytes`.
  /// \throw IoError as write_file_atomically (step "write"), or when the file is no
  ///        longer open (committed, failed or moved from).
  void write(std::span<const std::byte> bytes);
  /// Overwrites bytes already written, from byte `offset` on (a header patched at the
  /// end); the end of the file does not move.
  /// \throw IoError as write(), and when offset + bytes.size() > size().
  void write_at(std::uint64_t offset, std::span<const std::byte> bytes);
  /// Bytes written so far.
  std::uint64_t size() const { return size_; }

  /// Flushes the temporary file to disk, renames it over `path` and flushes the folder.
  /// Afterwards, and after any failure, the file is no longer open.
  /// \throw IoError as write_file_atomically.
  void commit();

  const std::filesystem::path& path() const { return path_; }

 private:
  /// Closes and removes the temporary file, then throws IoError for `step`.
  [[noreturn]] void fail(const std::string& step, int error);
  void check_open(const char* step) const;

  std::filesystem::path path_;
  std::filesystem::path temporary_;
  int fd_ = -1;
  std::uint64_t size_ = 0;
};

}  // namespace facerelay
