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

#include "core/errors.h"

// Layout (C3D.org, "The C3D File Format User Guide"): the file is a sequence of 512-byte
// blocks, numbered from 1. Block 1 is the header (16-bit words); the parameter section
// starts at the block named by the header's first byte, its four-byte preamble holding
// the number of parameter blocks and the processor type; the data section starts at
// POINT:DATA_START. Every multi-byte value is in the processor's byte order and float
// format: Intel little-endian IEEE, MIPS big-endian IEEE, DEC little-endian 16-bit
// words with VAX F-floating reals.

namespace facerelay {

namespace {

constexpr std::size_t kBlockSize = 512;
constexpr std::uint8_t kKey = 0x50;
constexpr int kParameterTypeChar = -1;
constexpr int kParameterTypeByte = 1;
constexpr int kParameterTypeInt16 = 2;
constexpr int kParameterTypeFloat = 4;
/// Largest payload a parameter may carry: its "offset to next item" is a signed 16-bit
/// count that covers the payload and a few bytes of item header.
constexpr std::size_t kMaxParameterBytes = 32000;

std::string hex_byte(unsigned v) {
  static const char* digits = "0123456789abcdef";
  std::string s = "0x";
  s += digits[(v >> 4) & 0xf];
  s += digits[v & 0xf];
  return s;
}

bool is_known_processor(unsigned byte) { return byte >= 84 && byte <= 86; }

// --- Scalars in the processor's encoding -------------------------------------------

std::uint16_t load_u16(const std::uint8_t* p, C3dProcessor proc) {
  if (proc == C3dProcessor::Mips) return static_cast<std::uint16_t>((p[0] << 8) | p[1]);
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}

std::int16_t load_i16(const std::uint8_t* p, C3dProcessor proc) {
  return static_cast<std::int16_t>(load_u16(p, proc));
}

void store_u16(std::uint8_t* p, std::uint16_t v, C3dProcessor proc) {
  if (proc == C3dProcessor::Mips) {
    p[0] = static_cast<std::uint8_t>(v >> 8);
    p[1] = static_cast<std::uint8_t>(v & 0xff);
  } else {
    p[0] = static_cast<std::uint8_t>(v & 0xff);
    p[1] = static_cast<std::uint8_t>(v >> 8);
  }
}

void store_i16(std::uint8_t* p, std::int16_t v, C3dProcessor proc) {
  store_u16(p, static_cast<std::uint16_t>(v), proc);
}

/// A VAX F-floating value, given its 32 bits arranged like an IEEE single (sign, 8-bit
/// exponent, 23-bit fraction): value = (1 + f / 2^23) * 2^(e - 129), zero when e = 0.
/// This is the IEEE value of the same bits divided by 4, but computed without IEEE's
/// infinities (VAX e = 255 is an ordinary number).
double vax_value(std::uint32_t bits) {
  const unsigned e = (bits >> 23) & 0xffu;
  if (e == 0) return 0.0;  // zero (sign 0) or a reserved operand (sign 1): read as zero
  const double fraction = static_cast<double>(bits & 0x7fffffu) / 8388608.0;
  const double magnitude = std::ldexp(1.0 + fraction, static_cast<int>(e) - 129);
  return (bits >> 31) != 0 ? -magnitude : magnitude;
}

/// The VAX F-floating bits (IEEE-like arrangement) of `v`, or nullopt when |v| is too
/// large (>= 2^127). Values below VAX's smallest normal, 2^-128, become zero.
std::optional<std::uint32_t> vax_bits(float v) {
  if (v == 0.0f || !std::isfinite(v)) {
    if (v == 0.0f) return 0u;
    return std::nullopt;
  }
  int k = 0;
  const double m = std::frexp(std::fabs(static_cast<double>(v)), &k);  // v = m * 2^k
  const int e = k + 128;
  if (e > 255) return std::nullopt;
  if (e < 1) return 0u;
  const auto fraction = static_cast<std::uint32_t>((2.0 * m - 1.0) * 8388608.0);
  const std::uint32_t sign = v < 0.0f ? 0x80000000u : 0u;
  return sign | (static_cast<std::uint32_t>(e) << 23) | fraction;
}

double load_f32(const std::uint8_t* p, C3dProcessor proc) {
  switch (proc) {
    case C3dProcessor::Intel:
      return std::bit_cast<float>(static_cast<std::uint32_t>(
          p[0] | (p[1] << 8) | (p[2] << 16) | (static_cast<std::uint32_t>(p[3]) << 24)));
    case C3dProcessor::Mips:
      return std::bit_cast<float>(static_cast<std::uint32_t>(
          (static_cast<std::uint32_t>(p[0]) << 24) | (p[1] << 16) | (p[2] << 8) | p[3]));
    case C3dProcessor::Dec:
      // The high 16-bit word comes first; each word is little-endian.
      return vax_value(static_cast<std::uint32_t>(p[2] | (p[3] << 8) | (p[0] << 16) |
                                                  (static_cast<std::uint32_t>(p[1]) << 24)));
  }
  return 0.0;
}

/// Stores `v` as a 32-bit real; false when the processor's format cannot hold it.
bool store_f32(std::uint8_t* p, float v, C3dProcessor proc) {
  std::uint32_t bits = 0;
  switch (proc) {
    case C3dProcessor::Intel:
    case C3dProcessor::Mips:
      if (!std::isfinite(v)) return false;
      bits = std::bit_cast<std::uint32_t>(v);
      break;
    case C3dProcessor::Dec: {
      const auto vax = vax_bits(v);
      if (!vax) return false;
      bits = *vax;
      break;
    }
  }
  if (proc == C3dProcessor::Intel) {
    for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(bits >> (8 * i));
  } else if (proc == C3dProcessor::Mips) {
    for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(bits >> (8 * (3 - i)));
  } else {
    p[0] = static_cast<std::uint8_t>(bits >> 16);
    p[1] = static_cast<std::uint8_t>(bits >> 24);
    p[2] = static_cast<std::uint8_t>(bits);
    p[3] = static_cast<std::uint8_t>(bits >> 8);
  }
  return true;
}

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

// --- Writing ------------------------------------------------------------------------

/// Builds the parameter section in a processor's encoding.
class ParameterWriter {
 public:
  static constexpr std::size_t kPreambleBytes = 4;

  explicit ParameterWriter(C3dProcessor proc) : proc_(proc) {}

  void group(int id, const std::string& name, const std::string& description) {
    begin_item(name, -id);
    const std::size_t next_at = reserve(2);
    bytes_.push_back(static_cast<std::uint8_t>(description.size()));
    bytes_.insert(bytes_.end(), description.begin(), description.end());
    end_item(next_at);
  }

  /// Returns where the values start in the finished section, for later patching.
  std::size_t int16(int group, const std::string& name, std::vector<std::int16_t> values,
                    bool is_scalar = true) {
    std::vector<std::uint8_t> data(2 * values.size());
    for (std::size_t i = 0; i < values.size(); ++i) store_i16(&data[2 * i], values[i], proc_);
    std::vector<int> dims;
    if (!is_scalar || values.size() != 1) dims.push_back(static_cast<int>(values.size()));
    return parameter(group, name, kParameterTypeInt16, dims, data);
  }

  void real(int group, const std::string& name, float value) {
    std::vector<std::uint8_t> data(4);
    store_f32(data.data(), value, proc_);
    parameter(group, name, kParameterTypeFloat, {}, data);
  }

  /// A character array of `values.size()` strings padded to `width`.
  void strings(int group, const std::string& name, const std::vector<std::string>& values,
               std::size_t width) {
    std::vector<std::uint8_t> data;
    for (const auto& v : values) {
      std::string padded = v;
      padded.resize(width, ' ');
      data.insert(data.end(), padded.begin(), padded.end());
    }
    parameter(group, name, kParameterTypeChar,
              {static_cast<int>(width), static_cast<int>(values.size())}, data);
  }

  void text(int group, const std::string& name, const std::string& value) {
    parameter(group, name, kParameterTypeChar, {static_cast<int>(value.size())},
              std::vector<std::uint8_t>(value.begin(), value.end()));
  }

  /// The finished section: preamble, items, zero padding to whole blocks.
  std::vector<std::uint8_t> blocks(std::size_t* block_count) {
    // The last item's offset is zero: readers stop there.
    if (last_next_at_ != 0) store_i16(&bytes_[last_next_at_], 0, proc_);
    // Two zero bytes after the items: a zero name length also ends the section.
    *block_count = (kPreambleBytes + bytes_.size() + 2 + kBlockSize - 1) / kBlockSize;
    std::vector<std::uint8_t> out(*block_count * kBlockSize, 0);
    out[0] = 1;
    out[1] = kKey;
    out[2] = static_cast<std::uint8_t>(*block_count);
    out[3] = static_cast<std::uint8_t>(proc_);
    std::copy(bytes_.begin(), bytes_.end(), out.begin() + kPreambleBytes);
    return out;
  }

 private:
  std::size_t parameter(int group, const std::string& name, int type, const std::vector<int>& dims,
                        const std::vector<std::uint8_t>& data) {
    begin_item(name, group);
    const std::size_t next_at = reserve(2);
    bytes_.push_back(static_cast<std::uint8_t>(static_cast<std::int8_t>(type)));
    bytes_.push_back(static_cast<std::uint8_t>(dims.size()));
    for (int d : dims) bytes_.push_back(static_cast<std::uint8_t>(d));
    const std::size_t data_at = bytes_.size() + kPreambleBytes;
    bytes_.insert(bytes_.end(), data.begin(), data.end());
    bytes_.push_back(0);  // no description
    end_item(next_at);
    return data_at;
  }

  void begin_item(const std::string& name, int id) {
    bytes_.push_back(static_cast<std::uint8_t>(name.size()));
    bytes_.push_back(static_cast<std::uint8_t>(static_cast<std::int8_t>(id)));
    bytes_.insert(bytes_.end(), name.begin(), name.end());
  }

  std::size_t reserve(std::size_t n) {
    const std::size_t at = bytes_.size();
    bytes_.resize(at + n, 0);
    return at;
  }

  void end_item(std::size_t next_at) {
    store_i16(&bytes_[next_at], static_cast<std::int16_t>(bytes_.size() - next_at), proc_);
    last_next_at_ = next_at;
  }

  C3dProcessor proc_;
  std::vector<std::uint8_t> bytes_;
  std::size_t last_next_at_ = 0;
};

[[noreturn]] void write_fail(const std::filesystem::path& path, const std::string& what) {
  throw InvalidInputError("write_c3d: " + path.string() + ": " + what);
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

void write_c3d(const std::filesystem::path& path, const Take& take,
               const C3dWriteOptions& options) {
  take.check();
  const C3dProcessor proc = options.processor;
  if (!is_known_processor(static_cast<unsigned>(proc))) {
    write_fail(path, "unknown processor " + std::to_string(static_cast<int>(proc)));
  }
  const std::size_t points = take.marker_count();
  const std::size_t frames = take.frame_count();
  if (points == 0) write_fail(path, "the take has no markers");
  if (points > 65535) write_fail(path, std::to_string(points) + " markers, at most 65535 fit");
  std::size_t width = 1;
  for (const auto& name : take.marker_names) {
    if (name.size() > 255) {
      write_fail(path, "marker name '" + name.substr(0, 32) + "...' has " +
                           std::to_string(name.size()) + " characters, at most 255 fit");
    }
    width = std::max(width, name.size());
  }
  const double scale = options.is_float ? -1.0 : options.integer_scale;
  if (!options.is_float && !(scale > 0.0 && std::isfinite(scale))) {
    write_fail(path, "integer_scale must be positive, got " + std::to_string(scale));
  }

  // Data section, encoded first so that a position that does not fit fails before any
  // file is created.
  const std::size_t word_bytes = options.is_float ? 4 : 2;
  const std::size_t frame_bytes = 4 * points * word_bytes;
  std::vector<std::uint8_t> data(frames * frame_bytes);
  for (std::size_t f = 0; f < frames; ++f) {
    for (std::size_t m = 0; m < points; ++m) {
      std::uint8_t* sample = data.data() + f * frame_bytes + 4 * m * word_bytes;
      const bool is_valid = take.is_valid(f, m);
      const Eigen::Vector3d p = is_valid ? take.position(f, m) : Eigen::Vector3d::Zero();
      const double residual = is_valid ? 0.0 : -1.0;
      const auto bad_value = [&](double v, const std::string& why) {
        write_fail(path, "marker " + take.marker_names[m] + " frame " + std::to_string(f) +
                             ": value " + std::to_string(v) + " " + why);
      };
      if (options.is_float) {
        for (int k = 0; k < 3; ++k) {
          if (!store_f32(sample + 4 * k, static_cast<float>(p[k]), proc)) {
            bad_value(p[k], "does not fit a 32-bit real");
          }
        }
        store_f32(sample + 12, static_cast<float>(residual), proc);
      } else {
        for (int k = 0; k < 3; ++k) {
          const double steps = std::round(p[k] / scale);
          if (!(steps >= -32768.0 && steps <= 32767.0)) {
            bad_value(p[k], "does not fit 16 bits at scale " + std::to_string(scale));
          }
          store_i16(sample + 2 * k, static_cast<std::int16_t>(steps), proc);
        }
        store_i16(sample + 6, static_cast<std::int16_t>(residual), proc);
      }
    }
  }

  // Parameter section. Groups: POINT 1, ANALOG 2 (empty: some readers expect it),
  // TRIAL 3 (the 32-bit frame range for takes past 65535 frames).
  constexpr int kPoint = 1;
  constexpr int kAnalog = 2;
  constexpr int kTrial = 3;
  const auto u16 = [](std::size_t v) {
    return static_cast<std::int16_t>(static_cast<std::uint16_t>(v));
  };
  const std::size_t last_frame = std::min<std::size_t>(frames, 65535);
  ParameterWriter params(proc);
  params.group(kPoint, "POINT", "3-D point parameters");
  params.int16(kPoint, "USED", {u16(points)});
  params.real(kPoint, "SCALE", static_cast<float>(scale));
  params.real(kPoint, "RATE", static_cast<float>(take.rate_hz));
  params.int16(kPoint, "FRAMES", {u16(last_frame)});
  params.text(kPoint, "UNITS", units_name(take.units));
  // Labels in chunks: a dimension is one byte and a parameter's payload must fit the
  // signed 16-bit offset to the next item.
  const std::size_t per_chunk = std::min<std::size_t>(255, kMaxParameterBytes / width);
  for (std::size_t start = 0, k = 1; start < points; start += per_chunk, ++k) {
    const std::size_t end = std::min(points, start + per_chunk);
    const std::vector<std::string> chunk(
        take.marker_names.begin() + static_cast<std::ptrdiff_t>(start),
        take.marker_names.begin() + static_cast<std::ptrdiff_t>(end));
    const std::string suffix = k == 1 ? "" : std::to_string(k);
    params.strings(kPoint, "LABELS" + suffix, chunk, width);
    params.strings(kPoint, "DESCRIPTIONS" + suffix, std::vector<std::string>(chunk.size()), 1);
  }
  params.group(kAnalog, "ANALOG", "Analog data parameters");
  params.int16(kAnalog, "USED", {0});
  params.real(kAnalog, "RATE", static_cast<float>(take.rate_hz));
  params.group(kTrial, "TRIAL", "Trial parameters");
  params.int16(kTrial, "ACTUAL_START_FIELD", {1, 0}, false);
  params.int16(kTrial, "ACTUAL_END_FIELD", {u16(frames & 0xffff), u16(frames >> 16)}, false);

  // POINT:DATA_START depends on the section's own size: written as a placeholder,
  // patched once the size is known.
  const std::size_t data_start_at = params.int16(kPoint, "DATA_START", {0});
  std::size_t parameter_blocks = 0;
  std::vector<std::uint8_t> parameter_section = params.blocks(&parameter_blocks);
  if (parameter_blocks > 255) write_fail(path, "the parameter section exceeds 255 blocks");
  const std::size_t data_block = 2 + parameter_blocks;
  if (data_block > 65535) write_fail(path, "the parameter section is too large");
  store_i16(&parameter_section[data_start_at], u16(data_block), proc);

  // Header.
  std::vector<std::uint8_t> header(kBlockSize, 0);
  header[0] = 2;
  header[1] = kKey;
  const auto put_word = [&](int word, std::int16_t v) {
    store_i16(&header[2 * static_cast<std::size_t>(word - 1)], v, proc);
  };
  put_word(2, u16(points));
  put_word(3, 0);
  put_word(4, 1);
  put_word(5, u16(last_frame));
  put_word(6, 0);
  store_f32(&header[12], static_cast<float>(scale), proc);
  put_word(9, u16(data_block));
  put_word(10, 0);
  if (!store_f32(&header[20], static_cast<float>(take.rate_hz), proc)) {
    write_fail(path, "frame rate " + std::to_string(take.rate_hz) + " does not fit a 32-bit real");
  }

  data.resize((data.size() + kBlockSize - 1) / kBlockSize * kBlockSize, 0);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw IoError("write_c3d: cannot create " + path.string());
  for (const auto* part : {&header, &parameter_section, &data}) {
    out.write(reinterpret_cast<const char*>(part->data()),
              static_cast<std::streamsize>(part->size()));
  }
  out.close();
  if (!out) throw IoError("write_c3d: error while writing " + path.string());
}

}  // namespace facerelay
