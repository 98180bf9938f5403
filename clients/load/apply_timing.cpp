#include "clients/load/apply_timing.h"

#include <Eigen/Core>
#include <chrono>
#include <cstdint>
#include <memory>
#include <vector>

#include "clients/load/latency_summary.h"
#include "core/remapper.h"
#include "core/rig_file.h"

namespace facerelay::load {

ApplyTiming apply_timing(const std::filesystem::path& rig_file, const Take& take) {
  const auto rig = std::make_shared<const Rig>(read_rig(rig_file));
  const std::size_t K = rig->marker_count();
  std::vector<int> take_marker(K);
  for (std::size_t k = 0; k < K; ++k) take_marker[k] = take.marker_index(rig->marker_names[k]);
  const std::size_t frames = take.frame_count();
  std::vector<Eigen::Vector3d> markers(frames * K, Eigen::Vector3d::Zero());
  std::vector<std::uint8_t> valid(frames * K, 0);
  for (std::size_t f = 0; f < frames; ++f) {
    for (std::size_t k = 0; k < K; ++k) {
      if (take_marker[k] < 0) continue;
      const auto m = static_cast<std::size_t>(take_marker[k]);
      markers[f * K + k] = take.position(f, m);
      valid[f * K + k] = take.is_valid(f, m) ? 1 : 0;
    }
  }
  Remapper remapper(rig);
  remapper.calibrate(std::span(markers.data(), K), std::span(valid.data(), K));
  std::vector<float> out(rig->rest.size());
  std::vector<double> times_us;
  times_us.reserve(frames);
  using Clock = std::chrono::steady_clock;
  for (std::size_t f = 0; f < frames; ++f) {
    const std::span<const Eigen::Vector3d> frame(markers.data() + f * K, K);
    const std::span<const std::uint8_t> validity(valid.data() + f * K, K);
    const Clock::time_point start = Clock::now();
    remapper.apply(frame, validity, out);
    times_us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - start).count());
  }
  const LatencySummary s = summarize(std::move(times_us));
  return {frames, s.p50, s.p99, rig->vertex_count};
}

}  // namespace facerelay::load
