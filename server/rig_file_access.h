#pragma once
// How register_rig reaches rig files without letting a client read or overwrite anything
// else: a `rig_path` is opened only inside the configured rig directory, and every rig
// file (read from there or uploaded) is staged under a random name, mode 0600, before it
// is checked and loaded.
//
// Confinement: the path is joined to the rig directory (an absolute path must lie inside
// it), canonicalised with every symlink resolved, and must still lie inside the rig
// directory's canonical path; the last component is opened with O_NOFOLLOW, and the
// descriptor must be a regular file of at most `max_size` bytes whose first bytes pass
// the rig loader's header check. Whatever fails outside the directory, a missing file
// included, is answered the same way, so a reply does not tell what exists elsewhere;
// no error text quotes the file's bytes or an absolute path of the daemon's folders.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "server/remap_stage.h"

namespace facerelay::server {

/// A rig file opened inside the rig directory, or why not.
class OpenedRigFile {
 public:
  OpenedRigFile() = default;
  ~OpenedRigFile();
  OpenedRigFile(OpenedRigFile&& other) noexcept;
  OpenedRigFile& operator=(OpenedRigFile&&) = delete;
  OpenedRigFile(const OpenedRigFile&) = delete;

  bool is_open() const { return fd_ >= 0; }
  int fd() const { return fd_; }
  std::uint64_t size() const { return size_; }
  /// Why it is not open: a sentence for the client (no absolute path, no contents).
  const std::string& error() const { return error_; }
  /// True when the path was refused for lying outside the directory or not existing.
  bool is_not_found() const { return is_not_found_; }

 private:
  friend OpenedRigFile open_rig_file(const std::filesystem::path&, const std::string&,
                                     std::uint64_t, const RigFileCheck&);
  int fd_ = -1;
  std::uint64_t size_ = 0;
  std::string error_;
  bool is_not_found_ = false;
};

/// Opens `rig_path` inside `rig_directory` (see the file comment). `check` (may be
/// empty: no header check) gets the file's first kRigFileCheckSize bytes (fewer for a
/// shorter file).
OpenedRigFile open_rig_file(const std::filesystem::path& rig_directory, const std::string& rig_path,
                            std::uint64_t max_size, const RigFileCheck& check);

/// A rig file being checked: `<folder>/<prefix>.XXXXXX.tmp` created by mkstemps (O_EXCL,
/// mode 0600, a random name, so nothing planted there is followed or overwritten),
/// removed on destruction unless committed. The `.tmp` suffix makes the registry store
/// remove one left by a crash.
class StagedRigFile {
 public:
  /// \throw facerelay::IoError naming `prefix` (not the folder) when it cannot be created.
  StagedRigFile(const std::filesystem::path& folder, const std::string& prefix);
  ~StagedRigFile();
  StagedRigFile(const StagedRigFile&) = delete;
  StagedRigFile& operator=(const StagedRigFile&) = delete;

  const std::filesystem::path& path() const { return path_; }

  /// \throw facerelay::IoError
  void write(std::string_view bytes);
  /// Copies `size` bytes from `fd`'s start, 1 MiB at a time. \throw facerelay::IoError
  void copy_from(int fd, std::uint64_t size);
  /// Flushes to disk and closes. \throw facerelay::IoError
  void finish();
  /// Renames it to `target` (same folder) and fsyncs the folder. \throw facerelay::IoError
  void commit(const std::filesystem::path& target);

 private:
  std::filesystem::path path_;
  int fd_ = -1;
  bool is_committed_ = false;
};

/// `text` with every occurrence of each of `paths` (absolute folders of the daemon)
/// replaced by `<label>`: for error texts that go to clients.
std::string redacted(std::string text, const std::filesystem::path& path, std::string_view label);

}  // namespace facerelay::server
