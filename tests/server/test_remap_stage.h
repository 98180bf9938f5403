#pragma once
// A deterministic stand-in for core's rig runtime, for the server's tests only (a test
// double, not a remapping method): vertices = rest + the mean motion of the valid
// markers from the calibrated neutral (zero before calibration).
//
// Rig file format of the double, one `key values` line each:
//   vertices 20000
//   markers a b c d
//   throw_on_apply 1      (optional: apply throws, to test that the server survives it)
//   units mm              (optional: the rig's unit, mm, cm or m; default cm)
// Rest vertex i is (0.5 i, -0.25 i, 1 + i / 8): exact in float32 for i < 2^20.

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <span>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "server/remap_stage.h"

namespace facerelay::test {

inline float rest_coordinate(std::size_t vertex, std::size_t axis) {
  const auto i = static_cast<float>(vertex);
  return axis == 0 ? 0.5f * i : axis == 1 ? -0.25f * i : 1.0f + i / 8.0f;
}

class TestRemapStage final : public server::RemapStage {
 public:
  TestRemapStage(std::size_t vertex_count, std::vector<std::string> marker_names,
                 bool is_throwing = false, Units units = Units::Centimetres)
      : is_throwing_(is_throwing),
        units_(units),
        marker_names_(std::move(marker_names)),
        rest_(3 * vertex_count),
        neutral_(3 * marker_names_.size(), 0.0f) {
    for (std::size_t v = 0; v < vertex_count; ++v) {
      for (std::size_t a = 0; a < 3; ++a) rest_[3 * v + a] = rest_coordinate(v, a);
    }
  }

  std::size_t vertex_count() const override { return rest_.size() / 3; }
  std::span<const float> rest_positions() const override { return rest_; }
  std::span<const std::string> marker_names() const override { return marker_names_; }
  Units units() const override { return units_; }

  void calibrate(std::span<const float> markers, std::span<const std::uint8_t> validity) override {
    for (std::uint8_t v : validity) {
      if (v == 0) throw std::invalid_argument("TestRemapStage::calibrate: a marker is missing");
    }
    neutral_.assign(markers.begin(), markers.end());
  }

  server::FrameOutput apply(std::span<const float> markers, std::span<const std::uint8_t> validity,
                            std::span<float> out_vertices) override {
    if (is_throwing_) throw std::runtime_error("TestRemapStage::apply: asked to throw");
    double sum[3] = {0.0, 0.0, 0.0};
    std::size_t valid = 0;
    for (std::size_t m = 0; m < validity.size(); ++m) {
      if (validity[m] == 0) continue;
      ++valid;
      for (std::size_t a = 0; a < 3; ++a)
        sum[a] += double(markers[3 * m + a]) - neutral_[3 * m + a];
    }
    float mean[3] = {0.0f, 0.0f, 0.0f};
    for (std::size_t a = 0; a < 3; ++a) {
      if (valid > 0) mean[a] = static_cast<float>(sum[a] / static_cast<double>(valid));
    }
    for (std::size_t i = 0; i < rest_.size(); ++i) out_vertices[i] = rest_[i] + mean[i % 3];
    server::FrameOutput output;
    output.filled_marker_count = validity.size() - valid;
    return output;
  }

 private:
  bool is_throwing_;
  Units units_;
  std::vector<std::string> marker_names_;
  std::vector<float> rest_;
  std::vector<float> neutral_;
};

/// The factory the tests give the server: reads the double's rig file.
inline std::unique_ptr<server::RemapStage> load_test_rig(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("load_test_rig: cannot read '" + path.string() + "'");
  std::size_t vertex_count = 0;
  std::vector<std::string> markers;
  bool is_throwing = false;
  Units units = Units::Centimetres;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    std::string key;
    fields >> key;
    if (key == "vertices") {
      fields >> vertex_count;
    } else if (key == "markers") {
      for (std::string name; fields >> name;) markers.push_back(name);
    } else if (key == "throw_on_apply") {
      fields >> is_throwing;
    } else if (key == "units") {
      std::string name;
      fields >> name;
      const std::optional<Units> parsed = parse_units(name);
      if (!parsed) throw std::runtime_error("load_test_rig: unknown units '" + name + "'");
      units = *parsed;
    }
  }
  if (vertex_count == 0 || markers.empty()) {
    throw std::runtime_error("load_test_rig: '" + path.string() + "' names no vertices or markers");
  }
  return std::make_unique<TestRemapStage>(vertex_count, std::move(markers), is_throwing, units);
}

}  // namespace facerelay::test
