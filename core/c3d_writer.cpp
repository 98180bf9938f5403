#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "core/c3d.h"
#include "core/c3d_encoding.h"
#include "core/errors.h"

namespace facerelay {

namespace {

using namespace c3d_encoding;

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
