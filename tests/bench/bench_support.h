#pragma once
// What the per-frame benchmarks (apply_bench, correction_bench) share: the marker frames
// they cycle through (the actor's markers under jawOpen, mouthSmile_L, browInnerUp_L and
// eyeBlink_R at random weights, moved by a random head pose, one marker dropped in every
// fourth frame), and the memcpy baseline of a kernel's touched bytes.

#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <cstdint>
#include <cstring>
#include <memory>
#include <random>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/mesh.h"
#include "core/remapper.h"

namespace facerelay::bench {

using Markers = std::vector<Eigen::Vector3d>;

struct BenchFrames {
  Markers neutral;                                  ///< the actor's neutral markers
  std::vector<Markers> frames;                      ///< `count` frames
  std::vector<std::vector<std::uint8_t>> validity;  ///< per frame, 0 = dropped
};

/// `count` frames of `actor` under `layout` (seeded, the same on every run).
inline BenchFrames bench_frames(const FaceModel& model, const MarkerLayout& layout,
                                const Vertices& actor, int count = 32) {
  BenchFrames out;
  std::vector<int> vertices;
  for (const LayoutMarker& m : layout.markers) {
    vertices.push_back(m.vertex);
    out.neutral.push_back(actor.row(m.vertex).transpose());
  }
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const std::vector<std::string> names{"jawOpen", "mouthSmile_L", "browInnerUp_L", "eyeBlink_R"};
  for (int i = 0; i < count; ++i) {
    std::vector<double> w(model.expression_count(), 0.0);
    for (const std::string& name : names) {
      const int e = model.expression_index(name);
      if (e < 0) throw std::runtime_error("bench_frames: no expression " + name);
      w[static_cast<std::size_t>(e)] = unit(rng);
    }
    Vertices at;
    model.evaluate_at(actor, w, vertices, at);
    const Eigen::Vector3d axis =
        Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.3 * normal(rng), axis).toRotationMatrix();
    const Eigen::Vector3d t(normal(rng), normal(rng), normal(rng));
    Markers frame;
    for (Eigen::Index k = 0; k < at.rows(); ++k) frame.push_back(R * at.row(k).transpose() + t);
    std::vector<std::uint8_t> valid(frame.size(), 1);
    if (i % 4 == 3) valid[static_cast<std::size_t>(i) % valid.size()] = 0;
    out.frames.push_back(std::move(frame));
    out.validity.push_back(std::move(valid));
  }
  return out;
}

/// The benchmark loop of a calibrated Remapper: one frame of `frames` per iteration, in
/// turn; items processed = frames applied.
inline void apply_frames(benchmark::State& state, const std::shared_ptr<const Rig>& rig,
                         const RemapperOptions& options, const BenchFrames& frames) {
  Remapper remapper(rig, options);
  remapper.calibrate(frames.neutral);
  std::vector<float> out(rig->rest.size());
  std::size_t i = 0;
  for (auto _ : state) {
    const FrameResult r =
        remapper.apply(std::span<const Eigen::Vector3d>(frames.frames[i]), frames.validity[i], out);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
    i = (i + 1) % frames.frames.size();
  }
  state.SetItemsProcessed(state.iterations());
}

/// memcpy of `bytes / 2` from one buffer to another, so it reads and writes `bytes` in all:
/// SPEC.md's "same bytes the kernel must touch" for a kernel of `bytes` touched bytes.
inline void memcpy_half(benchmark::State& state, std::size_t bytes) {
  const std::size_t half = bytes / 2;
  std::vector<char> from(half, 1), to(half, 0);
  for (auto _ : state) {
    std::memcpy(to.data(), from.data(), half);
    benchmark::DoNotOptimize(to.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * 2 * half));
  state.counters["touched_bytes"] = static_cast<double>(bytes);
}

}  // namespace facerelay::bench
