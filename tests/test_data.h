#pragma once
// Where tests find the data shipped in the repository's data/ folder.

#include <filesystem>
#include <string>

namespace facerelay::test {

/// Absolute path of a file under data/, e.g. data_path("ict-facekit/generic_neutral_mesh.obj").
inline std::filesystem::path data_path(const std::string& relative) {
  return std::filesystem::path(FACERELAY_DATA_DIR) / relative;
}

/// The ICT face kit folder.
inline std::filesystem::path ict_kit() { return data_path("ict-facekit"); }

}  // namespace facerelay::test
