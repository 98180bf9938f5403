#pragma once
// The facerelay-rig executable run from a test (rig_cli_test, rig_mesh_cli_test): its exit
// status and output, and the helpers to write its command lines.

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace facerelay::test {

/// What a run of the executable gave.
struct CliRun {
  int status = -1;
  std::string out;
  std::string err;
};

/// A file's bytes ("" when it cannot be read).
inline std::string slurp(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// `s` as one shell word (no `'` inside).
inline std::string quoted(const std::string& s) { return "'" + s + "'"; }

/// Runs `executable` with `args` (shell words), its stdout and stderr through files in
/// `dir`.
inline CliRun run_cli(const std::string& executable, const std::string& args,
                      const std::filesystem::path& dir) {
  const std::filesystem::path out = dir / "stdout.txt";
  const std::filesystem::path err = dir / "stderr.txt";
  const std::string command =
      quoted(executable) + " " + args + " >" + quoted(out.string()) + " 2>" + quoted(err.string());
  const int raw = std::system(command.c_str());
  CliRun r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

}  // namespace facerelay::test
