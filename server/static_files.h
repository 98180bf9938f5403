#pragma once
// The viewer's files (`--viewer-directory`, clients/viewer/dist once built), as the HTTP
// port serves them (http_session.h). A request path maps to a file inside the directory:
// `/` and any path ending in `/` to its index.html; percent-escapes decoded; refused
// (kRefused, counted as viewer_path_refused): a path that does not start with `/`, holds a
// `..` segment, a backslash, a NUL or a bad escape; a file whose canonical path (symlinks
// followed) lies outside the directory; anything but a regular file. A missing file is
// kNotFound. Files over kMaxFileSize are not served. The content type follows the name's
// extension (.html .js .mjs .css .map .json .png .svg .wasm .ico .txt; others
// application/octet-stream).

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace facerelay::server {

enum class StaticStatus { kOk, kNotFound, kRefused };

/// What a request path found.
struct StaticLookup {
  StaticStatus status = StaticStatus::kNotFound;
  std::filesystem::path path;     ///< with kOk: the canonical file
  std::string_view content_type;  ///< with kOk
  std::string reason;             ///< otherwise: why, for a human (no daemon paths)
};

/// The content type of a file name, by its extension.
std::string_view content_type_of(const std::filesystem::path& name);

class StaticFiles {
 public:
  /// Largest file served, bytes.
  static constexpr std::uint64_t kMaxFileSize = 64u << 20;

  /// \throw facerelay::IoError when `directory` is no folder.
  explicit StaticFiles(const std::filesystem::path& directory);

  /// The file of request path `path` (the target without its query).
  StaticLookup find(std::string_view path) const;

  const std::filesystem::path& directory() const { return directory_; }

 private:
  std::filesystem::path directory_;  // canonical
};

}  // namespace facerelay::server
