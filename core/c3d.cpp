#include "core/c3d.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <unordered_set>
#include <vector>

#include "core/c3d_encoding.h"
#include "core/errors.h"

namespace facerelay {

namespace {

using namespace c3d_encoding;

// --- Reading ------------------------------------------------------------------------

std::string upper(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

std::string trimmed(std::string s) {
  const auto is_pad = [](char c) {
    return c == ' ' || c == '\0' || c == '\t' || c == '\r' || c == '\n';
  };
  while (!s.empty() && is_pad(s.back())) s.pop_back();
  std::size_t start = 0;
  while (start < s.size() && is_pad(s[start])) ++start;
  return s.substr(start);
}

/// One parameter as stored: its type, dimensions and raw payload bytes.
struct Parameter {
  int type = 0;
  std::vector<int> dims;
  std::vector<std::uint8_t> data;

  std::size_t element_count() const {
    std::size_t n = 1;
    for (int d : dims) n *= static_cast<std::size_t>(d);
    return n;
  }
};

/// The bytes of a C3D file and the errors that name it.
class C3dBytes {
 public:
  C3dBytes(const std::filesystem::path& path, std::vector<std::uint8_t> bytes)
      : path_(path), bytes_(std::move(bytes)) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw InvalidInputError("read_c3d: " + path_.string() + ": " + what);
  }

  std::size_t size() const { return bytes_.size(); }
  const std::uint8_t* at(std::size_t offset) const { return bytes_.data() + offset; }

 private:
  std::filesystem::path path_;
  std::vector<std::uint8_t> bytes_;
};

/// The parameter section, keyed "GROUP:NAME" in upper case.
class ParameterSection {
 public:
  ParameterSection(const C3dBytes& file, std::size_t begin, std::size_t end, C3dProcessor proc)
      : file_(file), proc_(proc) {
    parse(begin, end);
  }

  const Parameter* find(const std::string& key) const {
    const auto it = parameters_.find(key);
    return it == parameters_.end() ? nullptr : &it->second;
  }

  /// The first element of a byte, int16 or float parameter. Counts such as POINT:USED
  /// and POINT:FRAMES are int16 read as unsigned, as writers store counts past 32767.
  std::optional<double> number(const std::string& key) const {
    const Parameter* p = find(key);
    if (p == nullptr || p->element_count() == 0) return std::nullopt;
    switch (p->type) {
      case kParameterTypeByte:
        return p->data[0];
      case kParameterTypeInt16:
        return load_u16(p->data.data(), proc_);
      case kParameterTypeFloat:
        return load_f32(p->data.data(), proc_);
      default:
        file_.fail("parameter " + key + " holds characters, expected a number");
    }
  }

  /// The strings of a character parameter: dims[0] is the width, the other dimensions
  /// count the strings. Each string is trimmed of padding.
  std::vector<std::string> strings(const std::string& key) const {
    const Parameter* p = find(key);
    if (p == nullptr) return {};
    if (p->type != kParameterTypeChar) file_.fail("parameter " + key + " is not a string");
    if (p->dims.empty()) return {trimmed(std::string(p->data.begin(), p->data.end()))};
    const auto width = static_cast<std::size_t>(p->dims[0]);
    std::vector<std::string> out;
    if (width == 0) return out;
    for (std::size_t start = 0; start + width <= p->data.size(); start += width) {
      out.push_back(
          trimmed(std::string(p->data.begin() + static_cast<std::ptrdiff_t>(start),
                              p->data.begin() + static_cast<std::ptrdiff_t>(start + width))));
    }
    return out;
  }

 private:
  void parse(std::size_t begin, std::size_t end) {
    std::map<int, std::string> group_names;
    std::vector<std::pair<int, std::pair<std::string, Parameter>>> items;
    std::size_t offset = begin;
    while (offset + 2 <= end) {
      const int name_length =
          std::abs(static_cast<int>(static_cast<std::int8_t>(*file_.at(offset))));
      const int id = static_cast<std::int8_t>(*file_.at(offset + 1));
      if (name_length == 0 || id == 0) break;  // the section's terminator
      const std::size_t name_at = offset + 2;
      const std::size_t next_at = name_at + static_cast<std::size_t>(name_length);
      if (next_at + 2 > end) truncated(offset);
      const std::string name = upper(std::string(reinterpret_cast<const char*>(file_.at(name_at)),
                                                 static_cast<std::size_t>(name_length)));
      const int next = load_i16(file_.at(next_at), proc_);
      if (id < 0) {
        group_names[-id] = name;
      } else {
        items.push_back({id, {name, parse_parameter(name, next_at + 2, end)}});
      }
      if (next == 0) break;  // the last item
      if (next < 0) {
        file_.fail("parameter section: item " + name + " has a negative offset to the next item (" +
                   std::to_string(next) + ")");
      }
      offset = next_at + static_cast<std::size_t>(next);
      if (offset > end) {
        file_.fail("parameter section: item " + name + " points to byte " + std::to_string(offset) +
                   ", past the section's end at byte " + std::to_string(end));
      }
    }
    for (auto& [id, named] : items) {
      const auto g = group_names.find(id);
      const std::string group = g == group_names.end() ? "GROUP" + std::to_string(id) : g->second;
      parameters_.emplace(group + ":" + named.first, std::move(named.second));
    }
  }

  Parameter parse_parameter(const std::string& name, std::size_t at, std::size_t end) const {
    if (at + 2 > end) truncated(at);
    Parameter p;
    p.type = static_cast<std::int8_t>(*file_.at(at));
    if (p.type != kParameterTypeChar && p.type != kParameterTypeByte &&
        p.type != kParameterTypeInt16 && p.type != kParameterTypeFloat) {
      file_.fail("parameter " + name + " has unknown type " + std::to_string(p.type));
    }
    const std::size_t dim_count = *file_.at(at + 1);
    if (at + 2 + dim_count > end) truncated(at);
    for (std::size_t d = 0; d < dim_count; ++d) p.dims.push_back(*file_.at(at + 2 + d));
    const std::size_t bytes = p.element_count() * static_cast<std::size_t>(std::abs(p.type));
    const std::size_t data_at = at + 2 + dim_count;
    if (data_at + bytes > end) truncated(at);
    p.data.assign(file_.at(data_at), file_.at(data_at) + bytes);
    return p;
  }

  [[noreturn]] void truncated(std::size_t offset) const {
    file_.fail("truncated parameter section: an item at byte " + std::to_string(offset) +
               " runs past the section's end");
  }

  const C3dBytes& file_;
  C3dProcessor proc_;
  std::map<std::string, Parameter> parameters_;
};

std::vector<std::uint8_t> file_bytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("read_c3d: cannot open " + path.string());
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                  std::istreambuf_iterator<char>());
  if (in.bad()) throw IoError("read_c3d: error while reading " + path.string());
  return bytes;
}

Units units_of(const C3dBytes& file, const std::string& text) {
  if (text.empty()) return Units::Millimetres;
  if (const std::optional<Units> units = parse_units(text)) return *units;
  file.fail("unknown POINT:UNITS '" + text + "' (expected mm, cm or m)");
}

/// POINT:LABELS, then LABELS2, LABELS3, ... (files with more than 255 points).
std::vector<std::string> point_labels(const ParameterSection& params) {
  std::vector<std::string> labels = params.strings("POINT:LABELS");
  for (int k = 2; params.find("POINT:LABELS" + std::to_string(k)) != nullptr; ++k) {
    const auto more = params.strings("POINT:LABELS" + std::to_string(k));
    labels.insert(labels.end(), more.begin(), more.end());
  }
  return labels;
}

/// The first `count` labels, with generated names ("P<n>", 1-based) for missing or
/// empty ones and a "_<n>" suffix on repeats, so every marker has a unique name.
std::vector<std::string> marker_names(std::vector<std::string> labels, std::size_t count) {
  labels.resize(count);
  std::unordered_set<std::string> seen;
  for (std::size_t m = 0; m < count; ++m) {
    if (labels[m].empty()) labels[m] = "P" + std::to_string(m + 1);
    if (!seen.insert(labels[m]).second) {
      labels[m] += "_" + std::to_string(m + 1);
      seen.insert(labels[m]);
    }
  }
  return labels;
}

}  // namespace

Take read_c3d(const std::filesystem::path& path) {
  const C3dBytes file(path, file_bytes(path));

  // Header.
  if (file.size() < kBlockSize) {
    file.fail("truncated header: the file has " + std::to_string(file.size()) +
              " bytes, a C3D header needs 512");
  }
  if (*file.at(1) != kKey) {
    file.fail("not a C3D file: key byte is " + hex_byte(*file.at(1)) + ", expected 0x50");
  }
  const std::size_t parameter_block = *file.at(0);
  if (parameter_block < 2) {
    file.fail("header names block " + std::to_string(parameter_block) +
              " for the parameter section, which must follow the header");
  }
  const std::size_t parameter_begin = (parameter_block - 1) * kBlockSize;
  if (parameter_begin + 4 > file.size()) {
    file.fail("parameter section (block " + std::to_string(parameter_block) + ", byte " +
              std::to_string(parameter_begin) + ") lies past the end of the file (" +
              std::to_string(file.size()) + " bytes)");
  }
  const std::uint8_t processor_byte = *file.at(parameter_begin + 3);
  if (!is_known_processor(processor_byte)) {
    file.fail("unknown processor type " + std::to_string(processor_byte) +
              " (expected 84 Intel, 85 DEC or 86 MIPS)");
  }
  const auto proc = static_cast<C3dProcessor>(processor_byte);
  const std::size_t parameter_blocks = *file.at(parameter_begin + 2);
  std::size_t parameter_end = file.size();
  if (parameter_blocks > 0) {
    parameter_end = parameter_begin + parameter_blocks * kBlockSize;
    if (parameter_end > file.size()) {
      file.fail("truncated parameter section: " + std::to_string(parameter_blocks) +
                " blocks from byte " + std::to_string(parameter_begin) + " need " +
                std::to_string(parameter_end) + " bytes, the file has " +
                std::to_string(file.size()));
    }
  }
  const auto header_word = [&](int word) { return load_u16(file.at(2 * (word - 1)), proc); };
  const std::size_t header_points = header_word(2);
  const std::size_t analog_per_frame = header_word(3);
  const std::size_t first_frame = header_word(4);
  const std::size_t last_frame = header_word(5);
  const double header_scale = load_f32(file.at(12), proc);
  const std::size_t header_data_start = header_word(9);

  // Parameters.
  const ParameterSection params(file, parameter_begin + 4, parameter_end, proc);
  const auto used = params.number("POINT:USED");
  if (!used) file.fail("missing POINT:USED");
  const auto point_count = static_cast<std::size_t>(*used);
  if (point_count != header_points) {
    file.fail("header says " + std::to_string(header_points) + " points, POINT:USED says " +
              std::to_string(point_count));
  }
  const auto rate = params.number("POINT:RATE");
  if (!rate) file.fail("missing POINT:RATE");
  if (!(*rate > 0.0) || !std::isfinite(*rate)) {
    file.fail("POINT:RATE must be positive, got " + std::to_string(*rate));
  }
  const double scale = params.number("POINT:SCALE").value_or(header_scale);
  const bool is_float = scale < 0.0;
  if (!is_float && !(scale > 0.0 && std::isfinite(scale))) {
    file.fail("POINT:SCALE must be non-zero, got " + std::to_string(scale));
  }
  if (header_scale != 0.0 && (header_scale < 0.0) != is_float) {
    // The sign decides the data's word size: a disagreement leaves the layout unknown.
    file.fail("header scale factor " + std::to_string(header_scale) + " and POINT:SCALE " +
              std::to_string(scale) + " disagree on integer or float data");
  }
  std::size_t data_block = header_data_start;
  if (const auto start = params.number("POINT:DATA_START"); start && *start != 0.0) {
    data_block = static_cast<std::size_t>(*start);
    if (header_data_start != 0 && header_data_start != data_block) {
      file.fail("header says the data start at block " + std::to_string(header_data_start) +
                ", POINT:DATA_START says " + std::to_string(data_block));
    }
  }
  if (data_block <= parameter_block) {
    file.fail("data section (block " + std::to_string(data_block) +
              ") must follow the parameter section (block " + std::to_string(parameter_block) +
              ")");
  }
  // Frame count: TRIAL:ACTUAL_*_FIELD (32-bit, for takes past 65535 frames), else
  // POINT:FRAMES, else the header's frame range.
  std::size_t frame_count = last_frame >= first_frame ? last_frame - first_frame + 1 : 0;
  const Parameter* trial_start = params.find("TRIAL:ACTUAL_START_FIELD");
  const Parameter* trial_end = params.find("TRIAL:ACTUAL_END_FIELD");
  if (trial_start && trial_end && trial_start->type == kParameterTypeInt16 &&
      trial_end->type == kParameterTypeInt16 && trial_start->element_count() >= 2 &&
      trial_end->element_count() >= 2) {
    const auto field = [&](const Parameter& p) {
      return static_cast<std::size_t>(load_u16(&p.data[0], proc)) |
             (static_cast<std::size_t>(load_u16(&p.data[2], proc)) << 16);
    };
    const std::size_t a = field(*trial_start);
    const std::size_t b = field(*trial_end);
    frame_count = b >= a ? b - a + 1 : 0;
  } else if (const auto frames = params.number("POINT:FRAMES")) {
    frame_count = static_cast<std::size_t>(*frames);
  }

  // Data: per frame, X Y Z and the residual word for each point, then the analog samples.
  const std::size_t word_bytes = is_float ? 4 : 2;
  const std::size_t frame_bytes = (4 * point_count + analog_per_frame) * word_bytes;
  const std::size_t data_begin = (data_block - 1) * kBlockSize;
  const std::size_t data_end = data_begin + frame_count * frame_bytes;
  if (data_end > file.size()) {
    file.fail("truncated data section: " + std::to_string(frame_count) + " frames of " +
              std::to_string(frame_bytes) + " bytes from byte " + std::to_string(data_begin) +
              " need " + std::to_string(data_end) + " bytes, the file has " +
              std::to_string(file.size()));
  }

  Take take;
  take.rate_hz = *rate;
  const std::vector<std::string> units = params.strings("POINT:UNITS");
  take.units = units_of(file, units.empty() ? std::string() : units.front());
  take.marker_names = marker_names(point_labels(params), point_count);
  take.timestamps_s.resize(frame_count);
  for (std::size_t f = 0; f < frame_count; ++f) {
    take.timestamps_s[f] = static_cast<double>(f) / *rate;
  }
  take.timecodes.assign(frame_count, std::nullopt);
  take.frame_valid.assign(frame_count, 1);
  take.positions.resize(frame_count * point_count);
  take.valid.resize(frame_count * point_count);

  const double integer_scale = std::fabs(scale);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t f = 0; f < frame_count; ++f) {
    const std::uint8_t* frame = file.at(data_begin + f * frame_bytes);
    for (std::size_t m = 0; m < point_count; ++m) {
      const std::uint8_t* sample = frame + 4 * m * word_bytes;
      Eigen::Vector3d p;
      double residual = 0.0;
      if (is_float) {
        for (int k = 0; k < 3; ++k) p[k] = load_f32(sample + 4 * k, proc);
        residual = load_f32(sample + 12, proc);  // holds the integer residual word's value
      } else {
        for (int k = 0; k < 3; ++k) p[k] = load_i16(sample + 2 * k, proc) * integer_scale;
        residual = load_i16(sample + 6, proc);
      }
      // Only a negative residual marks a missing point; (0, 0, 0) with residual 0 is a
      // valid point at the origin. A non-finite float coordinate cannot be used either.
      const bool is_valid = residual >= 0.0 && p.allFinite();
      const std::size_t i = f * point_count + m;
      take.valid[i] = is_valid ? 1 : 0;
      take.positions[i] = is_valid ? p : Eigen::Vector3d(nan, nan, nan);
    }
  }
  return take;
}
}  // namespace facerelay
