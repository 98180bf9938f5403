#pragma once
// The figures facerelay-load reports: latency percentiles of a run, the ratios of a
// daemon run to its floor run, and the medians over repeated runs. Pure functions of
// the measured numbers.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace facerelay::load {

/// The q-quantile of `sorted` (ascending) by nearest rank: the value at rank
/// ceil(q · n), ranks counted from 1 and clamped to [1, n]; 0 when `sorted` is empty.
/// \pre 0 ≤ q ≤ 1, `sorted` ascending
double quantile(std::span<const double> sorted, double q);

/// The median of `values` (any order): the middle value, or the mean of the two middle
/// ones for an even count; 0 when empty.
double median(std::vector<double> values);

/// Latency percentiles of one rig in one run, microseconds.
struct LatencySummary {
  std::size_t count = 0;
  double p50 = 0.0;
  double p99 = 0.0;
  double p999 = 0.0;
  double max = 0.0;
};

/// The percentiles (nearest rank, see quantile) and the maximum of `values`.
LatencySummary summarize(std::vector<double> values);

/// A daemon run's percentiles divided by its floor's.
struct LatencyRatios {
  double p50 = 0.0;
  double p99 = 0.0;
  double p999 = 0.0;
};

/// e2e / floor, percentile by percentile; a percentile whose floor is 0 (no frames)
/// gives 0, which no real ratio is.
LatencyRatios latency_ratios(const LatencySummary& e2e, const LatencySummary& floor);

/// The worst rig's ratios: percentile by percentile, the largest e2e / floor over the
/// rigs (rig i of `e2e` against rig i of `floor`), rigs without frames on either side
/// skipped; all 0 when there is none.
/// \pre e2e.size() == floor.size()
LatencyRatios worst_ratios(std::span<const LatencySummary> e2e,
                           std::span<const LatencySummary> floor);

/// The medians over runs, percentile by percentile.
LatencyRatios median_ratios(std::span<const LatencyRatios> runs);

/// Bytes per second in MB (10^6 bytes); 0 for a non-positive time.
double megabytes_per_second(std::uint64_t bytes, double seconds);

}  // namespace facerelay::load
