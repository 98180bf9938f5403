#include "core/accuracy.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>

#include "core/errors.h"

namespace facerelay {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::size_t bin_count(const AccuracyOptions& options) {
  if (!(options.histogram_bin_mm > 0.0) || !std::isfinite(options.histogram_bin_mm) ||
      !(options.histogram_range_mm > 0.0) || !std::isfinite(options.histogram_range_mm)) {
    throw InvalidInputError("AccuracyAccumulator: histogram bin " +
                            std::to_string(options.histogram_bin_mm) + " mm and range " +
                            std::to_string(options.histogram_range_mm) +
                            " mm must be positive and finite");
  }
  return static_cast<std::size_t>(std::ceil(options.histogram_range_mm / options.histogram_bin_mm));
}

void check_range(const VertexRange& range, Eigen::Index vertex_count, const char* what) {
  if (range.last < range.first) return;
  if (range.first < 0 || range.last >= vertex_count) {
    throw InvalidInputError(std::string("AccuracyAccumulator: ") + what + " range [" +
                            std::to_string(range.first) + ", " + std::to_string(range.last) +
                            "] is not within the " + std::to_string(vertex_count) +
                            " rest vertices");
  }
}

/// Σ|p − g|² and Σ|g − r|² over a range.
std::pair<double, double> squared_sums(const Vertices& p, const Vertices& g, const Vertices& r,
                                       const VertexRange& range) {
  if (range.last < range.first) return {0.0, 0.0};
  const Eigen::Index n = range.last - range.first + 1;
  const double error = (p.middleRows(range.first, n) - g.middleRows(range.first, n)).squaredNorm();
  const double motion = (g.middleRows(range.first, n) - r.middleRows(range.first, n)).squaredNorm();
  return {error, motion};
}

double ratio_root(double error, double motion) {
  return motion > 0.0 ? std::sqrt(error / motion) : kNaN;
}

nlohmann::json number_or_null(double x) {
  return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr);
}

}  // namespace

ErrorHistogram::ErrorHistogram(double bin_width, std::size_t bin_count)
    : bin_width_(bin_width), min_(kNaN), max_(kNaN) {
  if (!(bin_width > 0.0) || !std::isfinite(bin_width) || bin_count == 0) {
    throw InvalidInputError("ErrorHistogram: bin width " + std::to_string(bin_width) +
                            " and bin count " + std::to_string(bin_count) + " must be positive");
  }
  bins_.assign(bin_count, 0);
}

void ErrorHistogram::add(double value) {
  if (!(value >= 0.0)) {
    ++rejected_count_;
    return;
  }
  const double bin = std::floor(value / bin_width_);
  if (bin < static_cast<double>(bins_.size())) {
    ++bins_[static_cast<std::size_t>(bin)];
  } else {
    ++overflow_;
  }
  if (count_ == 0) {
    min_ = max_ = value;
  } else {
    min_ = std::min(min_, value);
    max_ = std::max(max_, value);
  }
  ++count_;
}

double ErrorHistogram::percentile(double p) const {
  if (!(p >= 0.0 && p <= 1.0)) {
    throw InvalidInputError("ErrorHistogram::percentile: p = " + std::to_string(p) +
                            " is not in [0, 1]");
  }
  if (count_ == 0) return kNaN;
  const auto rank = std::max<std::uint64_t>(
      1, static_cast<std::uint64_t>(std::ceil(p * static_cast<double>(count_))));
  std::uint64_t seen = 0;
  for (std::size_t b = 0; b < bins_.size(); ++b) {
    seen += bins_[b];
    if (seen >= rank) {
      const double centre = (static_cast<double>(b) + 0.5) * bin_width_;
      return std::clamp(centre, min_, max_);
    }
  }
  return max_;  // the rank is in the overflow
}

std::string Accuracy::to_json() const {
  const nlohmann::json object = {
      {"method", method},
      {"frames", frames},
      {"rel_rms_narrow", number_or_null(rel_rms_narrow)},
      {"rel_rms_skin", number_or_null(rel_rms_skin)},
      {"p95_mm", number_or_null(p95_mm)},
      {"max_mm", number_or_null(max_mm)},
      {"lip_gap_p50_mm", number_or_null(lip_gap_p50_mm)},
      {"lip_gap_p95_mm", number_or_null(lip_gap_p95_mm)},
  };
  return object.dump();
}

AccuracyAccumulator::AccuracyAccumulator(Vertices rest, AccuracyOptions options)
    : rest_(std::move(rest)),
      options_(options),
      vertex_errors_(options.histogram_bin_mm, bin_count(options)),
      lip_gap_errors_(options.histogram_bin_mm, bin_count(options)) {
  const Eigen::Index n = rest_.rows();
  check_range(options_.narrow, n, "narrow");
  check_range(options_.skin, n, "skin");
  if (!(options_.millimetres_per_unit > 0.0) || !std::isfinite(options_.millimetres_per_unit)) {
    throw InvalidInputError("AccuracyAccumulator: millimetres_per_unit " +
                            std::to_string(options_.millimetres_per_unit) +
                            " must be positive and finite");
  }
  for (const int v : {options_.upper_lip_vertex, options_.lower_lip_vertex}) {
    if (v < -1 || v >= n) {
      throw InvalidInputError("AccuracyAccumulator: lip vertex " + std::to_string(v) +
                              " is not within the " + std::to_string(n) + " rest vertices");
    }
  }
}

void AccuracyAccumulator::add_frame(const Vertices& predicted, const Vertices& truth) {
  if (predicted.rows() != rest_.rows() || truth.rows() != rest_.rows()) {
    throw InvalidInputError("AccuracyAccumulator::add_frame: predicted has " +
                            std::to_string(predicted.rows()) + " rows and truth " +
                            std::to_string(truth.rows()) + ", the rest " +
                            std::to_string(rest_.rows()));
  }
  const auto [narrow_error, narrow_motion] = squared_sums(predicted, truth, rest_, options_.narrow);
  narrow_error_ += narrow_error;
  narrow_motion_ += narrow_motion;
  const auto [skin_error, skin_motion] = squared_sums(predicted, truth, rest_, options_.skin);
  skin_error_ += skin_error;
  skin_motion_ += skin_motion;

  const double mm = options_.millimetres_per_unit;
  for (int v = options_.skin.first; v <= options_.skin.last; ++v)
    vertex_errors_.add(mm * (predicted.row(v) - truth.row(v)).norm());

  const int u = options_.upper_lip_vertex;
  const int l = options_.lower_lip_vertex;
  if (u >= 0 && l >= 0) {
    const double gap_predicted = (predicted.row(u) - predicted.row(l)).norm();
    const double gap_true = (truth.row(u) - truth.row(l)).norm();
    lip_gap_errors_.add(mm * std::abs(gap_predicted - gap_true));
  }
  ++frames_;
}

Accuracy AccuracyAccumulator::result(const std::string& method) const {
  Accuracy a;
  a.method = method;
  a.frames = frames_;
  a.rel_rms_narrow = ratio_root(narrow_error_, narrow_motion_);
  a.rel_rms_skin = ratio_root(skin_error_, skin_motion_);
  a.p95_mm = vertex_errors_.percentile(0.95);
  a.max_mm = vertex_errors_.count() > 0 ? vertex_errors_.max() : kNaN;
  a.lip_gap_p50_mm = lip_gap_errors_.percentile(0.5);
  a.lip_gap_p95_mm = lip_gap_errors_.percentile(0.95);
  return a;
}

}  // namespace facerelay
