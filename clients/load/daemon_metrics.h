#pragma once
// The daemon's Prometheus text (GET /metrics on its metrics port): fetched over plain
// HTTP/1.0, and the samples of one metric summed, for the drop counters by reason.

#include <chrono>
#include <optional>
#include <string>
#include <string_view>

#include "clients/load/load_options.h"

namespace facerelay::load {

/// The sum of the samples of metric `name` whose label set contains `label` (for
/// example `reason="subscriber_queue"`; empty: every sample of `name`), over the lines of
/// Prometheus text `text`. Comment lines (#) and other metrics, including those whose
/// name only starts with `name`, are skipped.
/// \return empty when no sample matched or a matching value is not a number.
std::optional<double> metric_sum(std::string_view text, std::string_view name,
                                 std::string_view label = {});

/// The body of GET /metrics from `where`, within `timeout`.
/// \return empty when the connection fails, times out or the answer is not HTTP 200.
std::optional<std::string> fetch_metrics(const HostPort& where, std::chrono::milliseconds timeout);

}  // namespace facerelay::load
