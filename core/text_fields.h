#pragma once
// Small, locale-independent helpers for the line- and field-based take formats (TRC,
// Live Link Face CSV): reading a whole file, splitting lines and fields, strict number
// parsing and shortest round-trip number formatting. Header-only, internal to core.

#include <charconv>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "core/errors.h"

namespace facerelay::text {

/// The whole content of a file.
/// \throw IoError naming `function` and the file when it cannot be opened or read.
inline std::string read_file(const std::filesystem::path& path, const char* function) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw IoError(std::string(function) + ": cannot open '" + path.string() + "'");
  }
  std::ostringstream content;
  content << in.rdbuf();
  if (in.bad()) {
    throw IoError(std::string(function) + ": cannot read '" + path.string() + "'");
  }
  return std::move(content).str();
}

/// Writes `content` to a file, replacing it.
/// \throw IoError naming `function` and the file when it cannot be written.
inline void write_file(const std::filesystem::path& path, const std::string& content,
                       const char* function) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    throw IoError(std::string(function) + ": cannot open '" + path.string() + "' for writing");
  }
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  out.flush();
  if (!out) {
    throw IoError(std::string(function) + ": cannot write '" + path.string() + "'");
  }
}

/// Lines of `content`, split at '\n', each without its trailing '\r' (CRLF files). A
/// final line break does not start an empty last line. Views into `content`.
inline std::vector<std::string_view> split_lines(std::string_view content) {
  std::vector<std::string_view> lines;
  std::size_t start = 0;
  while (start < content.size()) {
    std::size_t end = content.find('\n', start);
    if (end == std::string_view::npos) end = content.size();
    std::string_view line = content.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    start = end + 1;
  }
  return lines;
}

/// Fields of `line` separated by `separator`; n separators give n + 1 fields.
inline std::vector<std::string_view> split_fields(std::string_view line, char separator) {
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  while (true) {
    const std::size_t end = line.find(separator, start);
    if (end == std::string_view::npos) {
      fields.push_back(line.substr(start));
      return fields;
    }
    fields.push_back(line.substr(start, end - start));
    start = end + 1;
  }
}

/// `s` without leading and trailing spaces and tabs.
inline std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

/// Parses the whole of `s` (surrounding blanks allowed, an optional leading '+') as a
/// decimal floating-point number. Returns false for anything else, including an empty
/// field and trailing characters; "nan" and "inf" parse (callers decide about them).
inline bool parse_double(std::string_view s, double& value) {
  s = trim(s);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  return ec == std::errc() && end == s.data() + s.size();
}

/// Parses the whole of `s` (surrounding blanks allowed) as a decimal integer.
inline bool parse_int(std::string_view s, long long& value) {
  s = trim(s);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  return ec == std::errc() && end == s.data() + s.size();
}

/// The shortest fixed-notation decimal that reads back as exactly `value` (no exponent,
/// so any text reader takes it). \pre `value` is finite.
inline std::string format_exact(double value) {
  char buffer[400];  // fixed notation of the smallest subnormal needs ~330 characters
  const auto [end, ec] =
      std::to_chars(buffer, buffer + sizeof buffer, value, std::chars_format::fixed);
  if (ec != std::errc()) return std::to_string(value);  // unreachable for finite doubles
  return std::string(buffer, end);
}

/// "'<file>' line <n>": the place in a message about a malformed line.
inline std::string where(const std::filesystem::path& path, std::size_t line_number) {
  return "'" + path.string() + "' line " + std::to_string(line_number);
}

}  // namespace facerelay::text
