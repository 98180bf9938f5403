#pragma once
// The command line of the facerelay tools that take `--name value` options: one parser
// and the number parsers, so every tool reports a bad command line the same way.

#include <cstdint>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace facerelay::cli {

/// A command line that cannot be run; the tools print it with their usage and exit 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Parsed options: `--name value`, `--name=value`, repeatable options and flags.
struct Options {
  std::map<std::string, std::vector<std::string>> values;  ///< in command-line order
  std::vector<std::string> flags;

  bool has(const std::string& name) const;
  /// The (first) value of `name`. \pre has(name) and `name` takes a value
  const std::string& value(const std::string& name) const;
  /// Every value of a repeatable option, empty when it was not given.
  std::vector<std::string> all(const std::string& name) const;
  /// The value of `name`. \throw UsageError "COMMAND needs NAME" when it was not given.
  const std::string& required(const std::string& command, const std::string& name) const;
};

/// Parses `args` (the program name excluded): `valued` options take one value and may
/// be given once, `repeatable` ones take one value each time, `flags` take none.
/// \throw UsageError naming the argument: a positional argument, an unknown option, a
///        missing value, a value given to a flag, a non-repeatable option given twice.
Options parse_options(const std::vector<std::string>& args, const std::vector<std::string>& valued,
                      const std::vector<std::string>& repeatable,
                      const std::vector<std::string>& flags);

/// A finite number. \throw UsageError naming `option` and `text` otherwise.
double parse_number(const std::string& option, const std::string& text);

/// A non-negative number of seconds. \throw UsageError naming `option` and `text` otherwise.
double parse_seconds(const std::string& option, const std::string& text);

/// A non-negative integer. \throw UsageError naming `option` and `text` otherwise.
std::uint64_t parse_count(const std::string& option, const std::string& text);

/// A tool's `main`: with `-h`, `--help` or `help` first, prints `usage` and returns 0;
/// else returns `run(arguments)`, the program name excluded. A UsageError prints "<program>:
/// <message>" and `usage` to stderr and returns 2; any other exception "<program>: <message>", 1.
/// stdout is line-buffered, so a tool's progress lines reach a pipe as they are printed.
int tool_main(const char* program, const char* usage, int argc, char** argv,
              const std::function<int(const std::vector<std::string>&)>& run);

}  // namespace facerelay::cli
