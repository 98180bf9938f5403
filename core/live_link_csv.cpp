#include "core/live_link_csv.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <string_view>
#include <unordered_set>
#include <vector>

#include "core/errors.h"
#include "core/text_fields.h"

namespace facerelay {

namespace {

constexpr const char* kRead = "read_live_link_csv";
constexpr const char* kWrite = "write_live_link_csv";
constexpr int kTimecodeBase = 60;  // Live Link Face counts frames at 60 fps
constexpr long long kSecondsPerDay = 86400;
constexpr double kCommonRates[] = {24.0, 25.0, 30.0, 50.0, 60.0};
constexpr double kSnapTolerance = 0.02;  // relative

[[noreturn]] void fail(const std::filesystem::path& path, std::size_t line_index,
                       const std::string& what) {
  throw InvalidInputError(std::string(kRead) + ": " + text::where(path, line_index + 1) + ": " +
                          what);
}

bool is_digits(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

int digits_value(std::string_view s) {
  int v = 0;
  for (char c : s) v = v * 10 + (c - '0');
  return v;
}

// "HH:MM:SS:FF" with an optional ".fraction" of a frame; false when malformed.
bool parse_timecode(std::string_view s, Timecode& tc) {
  const auto parts = text::split_fields(text::trim(s), ':');
  if (parts.size() != 4) return false;
  std::string_view frames = parts[3];
  std::string_view fraction;
  if (const std::size_t dot = frames.find('.'); dot != std::string_view::npos) {
    fraction = frames.substr(dot + 1);
    frames = frames.substr(0, dot);
    if (!is_digits(fraction) || fraction.size() > 9) return false;
  }
  for (const std::string_view p : {parts[0], parts[1], parts[2], frames}) {
    if (!is_digits(p) || p.size() > 2) return false;
  }
  tc.hours = digits_value(parts[0]);
  tc.minutes = digits_value(parts[1]);
  tc.seconds = digits_value(parts[2]);
  tc.frames = digits_value(frames);
  tc.base_rate = kTimecodeBase;
  tc.subframe = fraction.empty() ? 0.0 : digits_value(fraction) / std::pow(10.0, fraction.size());
  return tc.hours < 24 && tc.minutes < 60 && tc.seconds < 60 && tc.frames < kTimecodeBase;
}

// "HH:MM:SS:FF.mmm" on the 60 fps base, from a whole number of thousandths of a frame
// since midnight (wrapped into one day).
std::string format_timecode(long long milliframes) {
  constexpr long long kPerDay = 86400LL * kTimecodeBase * 1000;
  milliframes %= kPerDay;
  if (milliframes < 0) milliframes += kPerDay;
  const long long fraction = milliframes % 1000;
  long long frames = milliframes / 1000;
  const long long ff = frames % kTimecodeBase;
  long long seconds = frames / kTimecodeBase;
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%02lld:%02lld:%02lld:%02lld.%03lld", seconds / 3600,
                seconds / 60 % 60, seconds % 60, ff, fraction);
  return buffer;
}

long long milliframes_of(const Timecode& tc) {
  if (tc.base_rate == kTimecodeBase) {
    // Exact from the fields: a timecode read from a file keeps its digits.
    const long long whole =
        ((tc.hours * 60LL + tc.minutes) * 60LL + tc.seconds) * kTimecodeBase + tc.frames;
    return whole * 1000 + std::llround(tc.subframe * 1000.0);
  }
  return std::llround(tc.seconds_of_day() * kTimecodeBase * 1000.0);
}

double median(std::vector<double> v) {
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double upper = v[mid];
  if (v.size() % 2 == 1) return upper;
  const double lower = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

double snapped_rate(double measured) {
  double best = measured;
  double best_distance = kSnapTolerance;
  for (const double r : kCommonRates) {
    const double distance = std::abs(measured - r) / r;
    if (distance <= best_distance) {
      best = r;
      best_distance = distance;
    }
  }
  return best;
}

std::string_view without_bom(std::string_view s) {
  constexpr std::string_view kBom = "\xEF\xBB\xBF";
  if (s.substr(0, kBom.size()) == kBom) s.remove_prefix(kBom.size());
  return s;
}

void read_header(const std::filesystem::path& path, std::string_view line, Take& take) {
  const auto fields = text::split_fields(without_bom(line), ',');
  const std::string_view first = text::trim(fields[0]);
  const std::string_view second = fields.size() > 1 ? text::trim(fields[1]) : "";
  if (first != "Timecode" || (second != "BlendShapeCount" && second != "BlendshapeCount")) {
    fail(path, 0,
         "header must start 'Timecode,BlendShapeCount,', found '" +
             std::string(line.substr(0, 60)) + "'");
  }
  std::unordered_set<std::string_view> seen;
  for (std::size_t i = 2; i < fields.size(); ++i) {
    const std::string_view name = text::trim(fields[i]);
    if (name.empty()) fail(path, 0, "column " + std::to_string(i + 1) + " has no name");
    if (!seen.insert(name).second) {
      fail(path, 0, "channel '" + std::string(name) + "' appears twice");
    }
    take.channel_names.emplace_back(name);
  }
  if (take.channel_names.empty()) fail(path, 0, "the header names no channels");
}

}  // namespace

Take read_live_link_csv(const std::filesystem::path& path) {
  const std::string content = text::read_file(path, kRead);
  const std::vector<std::string_view> lines = text::split_lines(content);
  if (lines.empty()) fail(path, 0, "the file is empty");

  Take take;
  read_header(path, lines[0], take);
  const std::size_t n = take.channel_count();
  std::size_t end = lines.size();
  while (end > 1 && text::trim(lines[end - 1]).empty()) --end;
  const std::size_t rows = end - 1;
  if (rows < 2) {
    fail(path, end - 1,
         "the take has " + std::to_string(rows) +
             " rows; the frame rate needs at least two timecodes");
  }

  take.timestamps_s.reserve(rows);
  take.timecodes.reserve(rows);
  take.frame_valid.reserve(rows);
  take.channels.reserve(rows * n);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // Times relative to the first row, as whole seconds plus a frame part, so that the
  // seconds of the day (~1e5) do not eat the digits of the fraction.
  long long first_whole = 0;
  double first_part = 0.0;
  double previous = 0.0;
  long long day_offset = 0;
  for (std::size_t i = 1; i < end; ++i) {
    const auto fields = text::split_fields(lines[i], ',');
    Timecode tc;
    if (!parse_timecode(fields[0], tc)) {
      fail(path, i,
           "bad timecode '" + std::string(fields[0]) +
               "' (expected HH:MM:SS:FF.mmm, frames 0-59 at 60 fps)");
    }
    const long long whole = (tc.hours * 60LL + tc.minutes) * 60LL + tc.seconds;
    const double part = (tc.frames + tc.subframe) / kTimecodeBase;
    if (i == 1) {
      first_whole = whole;
      first_part = part;
    }
    double time = static_cast<double>(whole + day_offset - first_whole) + (part - first_part);
    if (i > 1 && time < previous) {
      if (previous - time <= 0.5 * kSecondsPerDay) {
        fail(
            path, i,
            "timecode '" + std::string(text::trim(fields[0])) + "' is earlier than the row before");
      }
      day_offset += kSecondsPerDay;  // passed midnight
      time += kSecondsPerDay;
    }
    previous = time;
    take.timestamps_s.push_back(time);
    take.timecodes.push_back(tc);

    if (fields.size() == 2 && text::trim(fields[1]) == "0") {  // tracking lost
      take.frame_valid.push_back(0);
      take.channels.insert(take.channels.end(), n, nan);
      continue;
    }
    if (fields.size() != 2 + n) {
      fail(path, i,
           "row has " + std::to_string(fields.size()) + " fields, expected " +
               std::to_string(2 + n) + " (timecode, count and " + std::to_string(n) +
               " channels) or 2 for a lost-tracking row 'timecode,0'");
    }
    long long count = 0;
    if (!text::parse_int(fields[1], count) || count != static_cast<long long>(n)) {
      fail(path, i,
           "BlendShapeCount '" + std::string(fields[1]) + "' is not the header's " +
               std::to_string(n) + " channels");
    }
    for (std::size_t c = 0; c < n; ++c) {
      double value = 0.0;
      if (!text::parse_double(fields[2 + c], value) || !std::isfinite(value)) {
        fail(path, i,
             "field " + std::to_string(3 + c) + " (" + take.channel_names[c] + ") is '" +
                 std::string(fields[2 + c]) + "', not a number");
      }
      take.channels.push_back(value);
    }
    take.frame_valid.push_back(1);
  }

  std::vector<double> steps(rows - 1);
  for (std::size_t f = 1; f < rows; ++f) {
    steps[f - 1] = take.timestamps_s[f] - take.timestamps_s[f - 1];
  }
  const double step = median(steps);
  if (!(step > 0.0)) {
    fail(path, 1, "the median timecode step is 0: no frame rate can be estimated");
  }
  take.rate_hz = snapped_rate(1.0 / step);
  take.check();
  return take;
}

void write_live_link_csv(const std::filesystem::path& path, const Take& take) {
  take.check();
  const std::size_t n = take.channel_count();
  if (n == 0) {
    throw InvalidInputError(std::string(kWrite) + ": the take has no channels to write to '" +
                            path.string() + "'");
  }
  std::string out = "Timecode,BlendShapeCount";
  for (const auto& name : take.channel_names) {
    if (text::trim(name).empty() || name.find_first_of(",\r\n") != std::string::npos) {
      throw InvalidInputError(std::string(kWrite) + ": channel name '" + name +
                              "' is empty or holds a comma or line break");
    }
    out += ',';
    out += name;
  }
  out += '\n';
  const std::string count = "," + std::to_string(n);
  for (std::size_t f = 0; f < take.frame_count(); ++f) {
    const auto& tc = take.timecodes[f];
    if (!tc && !std::isfinite(take.timestamps_s[f])) {
      throw InvalidInputError(std::string(kWrite) + ": frame " + std::to_string(f) +
                              " has neither a timecode nor a finite timestamp");
    }
    out += format_timecode(tc ? milliframes_of(*tc)
                              : std::llround(take.timestamps_s[f] * kTimecodeBase * 1000.0));
    if (!take.frame_valid[f]) {
      out += ",0\n";
      continue;
    }
    out += count;
    for (std::size_t c = 0; c < n; ++c) {
      const double v = take.channel(f, c);
      if (!std::isfinite(v)) {
        throw InvalidInputError(std::string(kWrite) + ": channel '" + take.channel_names[c] +
                                "' of valid frame " + std::to_string(f) + " is not finite");
      }
      out += ',';
      out += text::format_exact(v);
    }
    out += '\n';
  }
  text::write_file(path, out, kWrite);
}

const std::vector<ExpressionDrive>& arkit_to_ict() {
  // In the order of the Live Link Face header. Sided ARKit names end in Left/Right and
  // become _L/_R; JawLeft, JawRight, MouthLeft and MouthRight are motions towards a
  // side, unsided expressions in the kit.
  static const std::vector<ExpressionDrive> drives = {
      {"EyeBlinkLeft", "eyeBlink_L"},
      {"EyeLookDownLeft", "eyeLookDown_L"},
      {"EyeLookInLeft", "eyeLookIn_L"},
      {"EyeLookOutLeft", "eyeLookOut_L"},
      {"EyeLookUpLeft", "eyeLookUp_L"},
      {"EyeSquintLeft", "eyeSquint_L"},
      {"EyeWideLeft", "eyeWide_L"},
      {"EyeBlinkRight", "eyeBlink_R"},
      {"EyeLookDownRight", "eyeLookDown_R"},
      {"EyeLookInRight", "eyeLookIn_R"},
      {"EyeLookOutRight", "eyeLookOut_R"},
      {"EyeLookUpRight", "eyeLookUp_R"},
      {"EyeSquintRight", "eyeSquint_R"},
      {"EyeWideRight", "eyeWide_R"},
      {"JawForward", "jawForward"},
      {"JawRight", "jawRight"},
      {"JawLeft", "jawLeft"},
      {"JawOpen", "jawOpen"},
      {"MouthClose", "mouthClose"},
      {"MouthFunnel", "mouthFunnel"},
      {"MouthPucker", "mouthPucker"},
      {"MouthRight", "mouthRight"},
      {"MouthLeft", "mouthLeft"},
      {"MouthSmileLeft", "mouthSmile_L"},
      {"MouthSmileRight", "mouthSmile_R"},
      {"MouthFrownLeft", "mouthFrown_L"},
      {"MouthFrownRight", "mouthFrown_R"},
      {"MouthDimpleLeft", "mouthDimple_L"},
      {"MouthDimpleRight", "mouthDimple_R"},
      {"MouthStretchLeft", "mouthStretch_L"},
      {"MouthStretchRight", "mouthStretch_R"},
      {"MouthRollLower", "mouthRollLower"},
      {"MouthRollUpper", "mouthRollUpper"},
      {"MouthShrugLower", "mouthShrugLower"},
      {"MouthShrugUpper", "mouthShrugUpper"},
      {"MouthPressLeft", "mouthPress_L"},
      {"MouthPressRight", "mouthPress_R"},
      {"MouthLowerDownLeft", "mouthLowerDown_L"},
      {"MouthLowerDownRight", "mouthLowerDown_R"},
      {"MouthUpperUpLeft", "mouthUpperUp_L"},
      {"MouthUpperUpRight", "mouthUpperUp_R"},
      {"BrowDownLeft", "browDown_L"},
      {"BrowDownRight", "browDown_R"},
      {"BrowInnerUp", "browInnerUp_L"},
      {"BrowInnerUp", "browInnerUp_R"},
      {"BrowOuterUpLeft", "browOuterUp_L"},
      {"BrowOuterUpRight", "browOuterUp_R"},
      {"CheekPuff", "cheekPuff_L"},
      {"CheekPuff", "cheekPuff_R"},
      {"CheekSquintLeft", "cheekSquint_L"},
      {"CheekSquintRight", "cheekSquint_R"},
      {"NoseSneerLeft", "noseSneer_L"},
      {"NoseSneerRight", "noseSneer_R"},
  };
  return drives;
}

}  // namespace facerelay
