#pragma once
// Prometheus metrics of facerelayd: a lock-free latency histogram for the per-frame path
// and a writer of the text exposition format 0.0.4 (`# HELP`, `# TYPE`, one sample a
// line, counters named `..._total`, histograms as cumulative `_bucket{le="..."}`,
// `_sum` and `_count`).

#include <array>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace facerelay::server {

/// A latency histogram with fixed buckets (5 µs to 100 ms, then +Inf). `observe` is three
/// relaxed atomic adds: no lock, no allocation, safe from any thread; `write` reads a
/// snapshot that may be a few observations behind between buckets, sum and count.
class LatencyHistogram {
 public:
  /// Upper bounds of the buckets in seconds; the last bucket (+Inf) is implicit.
  static constexpr std::array<double, 13> kBoundsSeconds = {
      5e-6, 10e-6, 25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3, 100e-3};

  /// Counts one duration (negative ones count as zero).
  void observe(std::chrono::nanoseconds duration);

  /// Appends the `_bucket`, `_sum` (seconds) and `_count` lines of family `name`, each
  /// with `labels` (`stage="apply"`, or empty) before the `le` label.
  void write(std::string& out, std::string_view name, std::string_view labels) const;

  std::uint64_t count() const { return count_.load(std::memory_order_relaxed); }

 private:
  std::array<std::atomic<std::uint64_t>, kBoundsSeconds.size() + 1> buckets_{};
  std::atomic<std::uint64_t> sum_ns_{0};
  std::atomic<std::uint64_t> count_{0};
};

/// Builds a text exposition, family by family.
class MetricsText {
 public:
  /// Starts family `name` with its `# HELP` and `# TYPE` lines; `type` is "counter",
  /// "gauge" or "histogram".
  void family(std::string_view name, std::string_view type, std::string_view help);

  /// One sample line `name{labels} value`; `labels` as `a="x",b="y"` (escaped with
  /// `label`), or empty.
  void sample(std::string_view name, std::string_view labels, double value);

  /// The line of a histogram: see LatencyHistogram::write.
  void histogram(std::string_view name, std::string_view labels, const LatencyHistogram& h);

  /// `name="value"` with `\`, `"` and newlines escaped as the format requires.
  static std::string label(std::string_view name, std::string_view value);

  const std::string& text() const { return text_; }

 private:
  std::string text_;
};

}  // namespace facerelay::server
