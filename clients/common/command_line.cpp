#include "clients/common/command_line.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <exception>
#include <iostream>
#include <optional>
#include <system_error>

namespace facerelay::cli {

namespace {

bool contains(const std::vector<std::string>& list, const std::string& name) {
  return std::find(list.begin(), list.end(), name) != list.end();
}

}  // namespace

bool Options::has(const std::string& name) const {
  return values.count(name) != 0 || contains(flags, name);
}

const std::string& Options::value(const std::string& name) const { return values.at(name).front(); }

const std::string& Options::required(const std::string& command, const std::string& name) const {
  const auto it = values.find(name);
  if (it == values.end()) throw UsageError(command + " needs " + name);
  return it->second.front();
}

std::vector<std::string> Options::all(const std::string& name) const {
  const auto it = values.find(name);
  return it == values.end() ? std::vector<std::string>{} : it->second;
}

Options parse_options(const std::vector<std::string>& args, const std::vector<std::string>& valued,
                      const std::vector<std::string>& repeatable,
                      const std::vector<std::string>& flags) {
  Options options;
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string name = args[i];
    std::optional<std::string> value;
    if (name.rfind("--", 0) != 0) throw UsageError("unexpected argument '" + name + "'");
    if (const auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    if (contains(flags, name)) {
      if (value) throw UsageError("option " + name + " takes no value");
      if (contains(options.flags, name)) throw UsageError("option " + name + " given twice");
      options.flags.push_back(name);
      continue;
    }
    if (!contains(valued, name) && !contains(repeatable, name))
      throw UsageError("unknown option '" + name + "'");
    if (!value) {
      if (i + 1 >= args.size()) throw UsageError("option " + name + " needs a value");
      value = args[++i];
    }
    if (options.values.count(name) != 0 && !contains(repeatable, name))
      throw UsageError("option " + name + " given twice");
    options.values[name].push_back(*value);
  }
  return options;
}

double parse_number(const std::string& option, const std::string& text) {
  double value = 0.0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end || !std::isfinite(value))
    throw UsageError("option " + option + " needs a number, got '" + text + "'");
  return value;
}

double parse_seconds(const std::string& option, const std::string& text) {
  double value = 0.0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end || !(value >= 0.0) || !std::isfinite(value)) {
    throw UsageError("option " + option + " needs a non-negative number of seconds, got '" + text +
                     "'");
  }
  return value;
}

std::uint64_t parse_count(const std::string& option, const std::string& text) {
  std::uint64_t value = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end)
    throw UsageError("option " + option + " needs a non-negative integer, got '" + text + "'");
  return value;
}

int tool_main(const char* program, const char* usage, int argc, char** argv,
              const std::function<int(const std::vector<std::string>&)>& run) {
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  const std::vector<std::string> args(argv + 1, argv + argc);
  try {
    if (!args.empty() && (args[0] == "-h" || args[0] == "--help" || args[0] == "help")) {
      std::cout << usage;
      return 0;
    }
    return run(args);
  } catch (const UsageError& e) {
    std::cerr << program << ": " << e.what() << "\n" << usage;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << program << ": " << e.what() << "\n";
    return 1;
  }
}

}  // namespace facerelay::cli
