#include "clients/load/latency_summary.h"

#include <algorithm>
#include <cmath>

namespace facerelay::load {

double quantile(std::span<const double> sorted, double q) {
  if (sorted.empty()) return 0.0;
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(sorted.size())));
  return sorted[std::clamp<std::size_t>(rank, 1, sorted.size()) - 1];
}

double median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const std::size_t n = values.size();
  std::sort(values.begin(), values.end());
  return n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

LatencySummary summarize(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  LatencySummary s;
  s.count = values.size();
  s.p50 = quantile(values, 0.5);
  s.p99 = quantile(values, 0.99);
  s.p999 = quantile(values, 0.999);
  s.max = values.empty() ? 0.0 : values.back();
  return s;
}

namespace {

double ratio(double e2e, double floor) { return floor > 0.0 ? e2e / floor : 0.0; }

}  // namespace

LatencyRatios latency_ratios(const LatencySummary& e2e, const LatencySummary& floor) {
  return {ratio(e2e.p50, floor.p50), ratio(e2e.p99, floor.p99), ratio(e2e.p999, floor.p999)};
}

LatencyRatios worst_ratios(std::span<const LatencySummary> e2e,
                           std::span<const LatencySummary> floor) {
  LatencyRatios worst;
  const std::size_t n = std::min(e2e.size(), floor.size());
  for (std::size_t i = 0; i < n; ++i) {
    if (e2e[i].count == 0 || floor[i].count == 0) continue;
    const LatencyRatios r = latency_ratios(e2e[i], floor[i]);
    worst.p50 = std::max(worst.p50, r.p50);
    worst.p99 = std::max(worst.p99, r.p99);
    worst.p999 = std::max(worst.p999, r.p999);
  }
  return worst;
}

LatencyRatios median_ratios(std::span<const LatencyRatios> runs) {
  std::vector<double> p50, p99, p999;
  for (const LatencyRatios& r : runs) {
    p50.push_back(r.p50);
    p99.push_back(r.p99);
    p999.push_back(r.p999);
  }
  return {median(std::move(p50)), median(std::move(p99)), median(std::move(p999))};
}

double megabytes_per_second(std::uint64_t bytes, double seconds) {
  return seconds > 0.0 ? static_cast<double>(bytes) / seconds / 1e6 : 0.0;
}

}  // namespace facerelay::load
