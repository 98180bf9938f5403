#pragma once
// Where tests find the data shipped in the repository's data/ folder.

#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>

namespace facerelay::test {

/// Absolute path of a file under data/, e.g. data_path("ict-facekit/generic_neutral_mesh.obj").
inline std::filesystem::path data_path(const std::string& relative) {
  return std::filesystem::path(FACERELAY_DATA_DIR) / relative;
}

/// The ICT face kit folder.
inline std::filesystem::path ict_kit() { return data_path("ict-facekit"); }

/// A directory of its own under the system's temporary folder, made on construction and
/// removed with everything in it on destruction.
class ScratchDir {
 public:
  /// `name` plus the process id, so test processes that ctest runs in parallel never share.
  explicit ScratchDir(const std::string& name)
      : path_(std::filesystem::temp_directory_path() / (name + "_" + std::to_string(::getpid()))) {
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

/// The test program's scratch directory (one per program, named on first use), removed
/// when the program exits.
inline const std::filesystem::path& scratch_dir(const std::string& name) {
  static const ScratchDir dir(name);
  return dir.path();
}

}  // namespace facerelay::test
