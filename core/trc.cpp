#include "core/trc.h"

#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/errors.h"
#include "core/text_fields.h"

namespace facerelay {

namespace {

constexpr const char* kRead = "read_trc";
constexpr const char* kWrite = "write_trc";

// Header lines, 0-based: path line, keys, values, names, coordinate labels.
constexpr std::size_t kKeysLine = 1;
constexpr std::size_t kValuesLine = 2;
constexpr std::size_t kNamesLine = 3;
constexpr std::size_t kLabelsLine = 4;

[[noreturn]] void fail(const std::filesystem::path& path, std::size_t line_index,
                       const std::string& what) {
  throw InvalidInputError(std::string(kRead) + ": " + text::where(path, line_index + 1) + ": " +
                          what);
}

bool is_blank(std::string_view line) { return text::trim(line).empty(); }

Units units_field(const std::filesystem::path& path, std::string_view field) {
  const std::string_view u = text::trim(field);
  if (const std::optional<Units> units = parse_units(u)) return *units;
  fail(path, kValuesLine,
       "unknown Units '" + std::string(u) + "' (expected \"mm\", \"cm\" or \"m\")");
}

// The header's keys (line 2) paired with their values (line 3).
std::map<std::string, std::string, std::less<>> header_values(
    const std::filesystem::path& path, const std::vector<std::string_view>& lines) {
  const auto keys = text::split_fields(lines[kKeysLine], '\t');
  const auto values = text::split_fields(lines[kValuesLine], '\t');
  std::map<std::string, std::string, std::less<>> header;
  for (std::size_t i = 0; i < keys.size(); ++i) {
    const std::string_view key = text::trim(keys[i]);
    if (key.empty()) continue;
    if (i >= values.size() || text::trim(values[i]).empty()) {
      fail(path, kValuesLine, "no value for header key '" + std::string(key) + "'");
    }
    header.emplace(std::string(key), std::string(text::trim(values[i])));
  }
  return header;
}

const std::string& required(const std::map<std::string, std::string, std::less<>>& header,
                            const std::filesystem::path& path, const char* key) {
  const auto it = header.find(key);
  if (it == header.end()) {
    fail(path, kKeysLine, std::string("header has no '") + key + "' column");
  }
  return it->second;
}

long long header_count(const std::map<std::string, std::string, std::less<>>& header,
                       const std::filesystem::path& path, const char* key) {
  const std::string& value = required(header, path, key);
  long long n = 0;
  if (!text::parse_int(value, n) || n < 0) {
    fail(path, kValuesLine, std::string(key) + " '" + value + "' is not a non-negative integer");
  }
  return n;
}

// Parses one data row into the take (frame `frame`).
void read_row(const std::filesystem::path& path, std::size_t line_index, std::string_view line,
              Take& take, double& time) {
  const std::size_t markers = take.marker_count();
  const std::size_t expected = 2 + 3 * markers;
  const auto fields = text::split_fields(line, '\t');
  if (fields.size() < expected) {
    fail(path, line_index,
         "row has " + std::to_string(fields.size()) + " fields, expected " +
             std::to_string(expected) + " (Frame#, Time and 3 per marker for " +
             std::to_string(markers) + " markers)");
  }
  for (std::size_t i = expected; i < fields.size(); ++i) {
    if (!is_blank(fields[i])) {
      fail(path, line_index,
           "row has " + std::to_string(fields.size()) + " fields, expected " +
               std::to_string(expected) + "; field " + std::to_string(i + 1) + " is '" +
               std::string(fields[i]) + "'");
    }
  }
  long long frame_number = 0;
  if (!text::parse_int(fields[0], frame_number)) {
    fail(path, line_index, "Frame# '" + std::string(fields[0]) + "' is not an integer");
  }
  if (!text::parse_double(fields[1], time) || !std::isfinite(time)) {
    fail(path, line_index, "Time '" + std::string(fields[1]) + "' is not a number");
  }
  static const char* const kAxes[3] = {"X", "Y", "Z"};
  for (std::size_t m = 0; m < markers; ++m) {
    double xyz[3];
    int empty = 0;
    int nan = 0;
    for (int a = 0; a < 3; ++a) {
      const std::string_view field = fields[2 + 3 * m + a];
      if (is_blank(field)) {
        ++empty;
        xyz[a] = std::numeric_limits<double>::quiet_NaN();
        continue;
      }
      if (!text::parse_double(field, xyz[a]) || std::isinf(xyz[a])) {
        fail(path, line_index,
             "field " + std::string(kAxes[a]) + std::to_string(m + 1) + " of marker '" +
                 take.marker_names[m] + "' is '" + std::string(field) + "', not a number");
      }
      if (std::isnan(xyz[a])) ++nan;
    }
    const bool missing = empty == 3 || nan == 3;
    if (!missing && (empty > 0 || nan > 0)) {
      fail(
          path, line_index,
          "marker '" + take.marker_names[m] + "' has some coordinates empty or NaN and others not");
    }
    const double q = std::numeric_limits<double>::quiet_NaN();
    take.positions.emplace_back(missing ? Eigen::Vector3d(q, q, q)
                                        : Eigen::Vector3d(xyz[0], xyz[1], xyz[2]));
    take.valid.push_back(missing ? 0 : 1);
  }
}

void append_number(std::string& out, double value) { out += text::format_exact(value); }

}  // namespace

Take read_trc(const std::filesystem::path& path) {
  const std::string content = text::read_file(path, kRead);
  const std::vector<std::string_view> lines = text::split_lines(content);
  if (lines.empty() || text::trim(text::split_fields(lines[0], '\t')[0]) != "PathFileType") {
    fail(path, 0, "not a TRC file (does not start with 'PathFileType')");
  }
  if (lines.size() <= kLabelsLine) {
    fail(path, lines.size() - 1, "header ends early: a TRC header has 5 lines");
  }

  const auto header = header_values(path, lines);
  Take take;
  const std::string& rate = required(header, path, "DataRate");
  if (!text::parse_double(rate, take.rate_hz) || !std::isfinite(take.rate_hz) ||
      !(take.rate_hz > 0.0)) {
    fail(path, kValuesLine, "DataRate '" + rate + "' is not a positive number");
  }
  const long long frames = header_count(header, path, "NumFrames");
  const long long markers = header_count(header, path, "NumMarkers");
  take.units = units_field(path, required(header, path, "Units"));

  const auto name_fields = text::split_fields(lines[kNamesLine], '\t');
  if (name_fields.size() < 2 || text::trim(name_fields[0]) != "Frame#" ||
      text::trim(name_fields[1]) != "Time") {
    fail(path, kNamesLine, "expected the marker-name line 'Frame#<tab>Time<tab><names>'");
  }
  for (std::size_t i = 2; i < name_fields.size(); ++i) {
    const std::string_view name = text::trim(name_fields[i]);
    if (!name.empty()) take.marker_names.emplace_back(name);
  }
  if (static_cast<long long>(take.marker_count()) != markers) {
    fail(path, kNamesLine,
         "the name line holds " + std::to_string(take.marker_count()) +
             " marker names but NumMarkers is " + std::to_string(markers));
  }

  // Data: from the first non-blank line after the coordinate labels to the last
  // non-blank line; a blank line in between is a short row.
  std::size_t first = kLabelsLine + 1;
  while (first < lines.size() && is_blank(lines[first])) ++first;
  std::size_t end = lines.size();
  while (end > first && is_blank(lines[end - 1])) --end;
  const std::size_t rows = end - first;
  if (static_cast<long long>(rows) != frames) {
    const std::string span =
        rows == 0 ? std::string("none")
                  : "lines " + std::to_string(first + 1) + " to " + std::to_string(end);
    fail(path, kValuesLine,
         "NumFrames is " + std::to_string(frames) + " but the file has " + std::to_string(rows) +
             " data rows (" + span + ")");
  }

  take.timestamps_s.reserve(rows);
  take.positions.reserve(rows * take.marker_count());
  take.valid.reserve(rows * take.marker_count());
  double first_time = 0.0;
  for (std::size_t i = first; i < end; ++i) {
    double time = 0.0;
    read_row(path, i, lines[i], take, time);
    if (i == first) first_time = time;
    take.timestamps_s.push_back(time - first_time);
  }
  take.timecodes.assign(rows, std::nullopt);
  take.frame_valid.assign(rows, 1);
  take.check();
  return take;
}

void write_trc(const std::filesystem::path& path, const Take& take) {
  take.check();
  const std::size_t markers = take.marker_count();
  const std::size_t frames = take.frame_count();
  if (markers == 0) {
    throw InvalidInputError(std::string(kWrite) + ": the take has no markers to write to '" +
                            path.string() + "'");
  }

  std::string out;
  out.reserve(256 + 16 * markers + frames * (16 + 3 * 12 * markers));
  const std::string rate = text::format_exact(take.rate_hz);
  const std::string n = std::to_string(frames);
  out += "PathFileType\t4\t(X/Y/Z)\t" + path.filename().string() + "\n";
  out +=
      "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
      "OrigDataStartFrame\tOrigNumFrames\n";
  out += rate + "\t" + rate + "\t" + n + "\t" + std::to_string(markers) + "\t" +
         units_name(take.units) + "\t" + rate + "\t1\t" + n + "\n";
  out += "Frame#\tTime";
  for (std::size_t m = 0; m < markers; ++m) {
    const std::string& name = take.marker_names[m];
    if (text::trim(name).empty() || name.find_first_of("\t\r\n") != std::string::npos) {
      throw InvalidInputError(std::string(kWrite) + ": marker name '" + name +
                              "' is empty or holds a tab or line break");
    }
    out += "\t" + name + "\t\t";  // each name heads its X, Y and Z columns
  }
  out += "\n\t";
  for (std::size_t m = 1; m <= markers; ++m) {
    const std::string k = std::to_string(m);
    out += "\tX" + k + "\tY" + k + "\tZ" + k;
  }
  out += "\n\n";

  for (std::size_t f = 0; f < frames; ++f) {
    out += std::to_string(f + 1);
    out += '\t';
    if (!std::isfinite(take.timestamps_s[f])) {
      throw InvalidInputError(std::string(kWrite) + ": timestamp of frame " + std::to_string(f) +
                              " is not finite");
    }
    append_number(out, take.timestamps_s[f]);
    for (std::size_t m = 0; m < markers; ++m) {
      if (!take.is_valid(f, m)) {
        out += "\t\t\t";
        continue;
      }
      const Eigen::Vector3d& p = take.position(f, m);
      if (!p.allFinite()) {
        throw InvalidInputError(std::string(kWrite) + ": valid marker '" + take.marker_names[m] +
                                "' of frame " + std::to_string(f) + " has a non-finite position");
      }
      for (int a = 0; a < 3; ++a) {
        out += '\t';
        append_number(out, p[a]);
      }
    }
    out += '\n';
  }
  text::write_file(path, out, kWrite);
}

}  // namespace facerelay
