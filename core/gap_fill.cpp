#include "core/gap_fill.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

#include "core/errors.h"

namespace facerelay {

namespace {

bool is_finite(const Eigen::Vector3d& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z());
}

void check_options(const GapFillOptions& options) {
  if (options.neighbours_per_ring <= 0 || options.ring_count <= 0) {
    throw InvalidInputError("GapFiller: neighbours_per_ring " +
                            std::to_string(options.neighbours_per_ring) + " and ring_count " +
                            std::to_string(options.ring_count) + " must be positive");
  }
}

std::vector<Eigen::Vector3d> checked_neutral(std::span<const Eigen::Vector3d> neutral) {
  for (std::size_t m = 0; m < neutral.size(); ++m) {
    if (!is_finite(neutral[m])) {
      throw InvalidInputError("GapFiller: neutral marker " + std::to_string(m) + " is not finite");
    }
  }
  return {neutral.begin(), neutral.end()};
}

// The distance below which two neutral markers count as coincident: inverse-distance
// weights are capped there instead of becoming infinite.
double min_distance(const std::vector<Eigen::Vector3d>& neutral) {
  if (neutral.empty()) return 1e-12;
  Eigen::Vector3d lo = neutral.front(), hi = neutral.front();
  for (const auto& p : neutral) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  return std::max(1e-9 * (hi - lo).norm(), 1e-300);
}

}  // namespace

GapFiller::GapFiller(std::span<const Eigen::Vector3d> neutral, const GapFillOptions& options)
    : neutral_(checked_neutral(neutral)) {
  check_options(options);
  ring_count_ = static_cast<std::size_t>(options.ring_count);
  ring_begin_.push_back(0);
  for (std::size_t m = 0; m < neutral_.size(); ++m) add_nearest_rings(m, options);
  is_source_.assign(neutral_.size(), 0);
  filled_.assign(neutral_.size(), 0);
}

GapFiller::GapFiller(std::span<const Eigen::Vector3d> neutral, const Triangles& key_triangles,
                     const GapFillOptions& options)
    : neutral_(checked_neutral(neutral)) {
  check_options(options);
  ring_count_ = static_cast<std::size_t>(options.ring_count);
  const std::size_t M = neutral_.size();

  std::vector<std::vector<int>> adjacent(M);
  for (Eigen::Index t = 0; t < key_triangles.rows(); ++t) {
    for (int c = 0; c < 3; ++c) {
      const int a = key_triangles(t, c);
      const int b = key_triangles(t, (c + 1) % 3);
      for (const int v : {a, b}) {
        if (v < 0 || static_cast<std::size_t>(v) >= M) {
          throw InvalidInputError("GapFiller: key triangle " + std::to_string(t) +
                                  " has marker index " + std::to_string(v) +
                                  ", not below the marker count " + std::to_string(M));
        }
      }
      if (a == b) continue;
      adjacent[static_cast<std::size_t>(a)].push_back(b);
      adjacent[static_cast<std::size_t>(b)].push_back(a);
    }
  }
  for (auto& list : adjacent) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }

  // Breadth-first rings: ring r holds the markers first reached after r + 1 edges.
  std::vector<int> depth(M, -1);
  std::vector<int> current, next;
  ring_begin_.push_back(0);
  for (std::size_t m = 0; m < M; ++m) {
    if (adjacent[m].empty()) {
      add_nearest_rings(m, options);
      continue;
    }
    std::fill(depth.begin(), depth.end(), -1);
    depth[m] = 0;
    current.assign(1, static_cast<int>(m));
    for (std::size_t r = 0; r < ring_count_; ++r) {
      next.clear();
      for (const int u : current) {
        for (const int v : adjacent[static_cast<std::size_t>(u)]) {
          if (depth[static_cast<std::size_t>(v)] >= 0) continue;
          depth[static_cast<std::size_t>(v)] = static_cast<int>(r) + 1;
          next.push_back(v);
        }
      }
      std::sort(next.begin(), next.end());
      add_ring(m, next);
      current.swap(next);
    }
  }
  is_source_.assign(M, 0);
  filled_.assign(M, 0);
}

void GapFiller::add_nearest_rings(std::size_t m, const GapFillOptions& options) {
  std::vector<int> others;
  for (std::size_t j = 0; j < neutral_.size(); ++j) {
    if (j != m) others.push_back(static_cast<int>(j));
  }
  // Stable: equal distances keep index order, so the rings are deterministic.
  std::stable_sort(others.begin(), others.end(), [&](int a, int b) {
    return (neutral_[static_cast<std::size_t>(a)] - neutral_[m]).squaredNorm() <
           (neutral_[static_cast<std::size_t>(b)] - neutral_[m]).squaredNorm();
  });
  const auto k = static_cast<std::size_t>(options.neighbours_per_ring);
  for (std::size_t r = 0; r < ring_count_; ++r) {
    const std::size_t begin = std::min(r * k, others.size());
    const std::size_t end = std::min(begin + k, others.size());
    add_ring(m, std::span<const int>(others.data() + begin, end - begin));
  }
}

void GapFiller::add_ring(std::size_t m, std::span<const int> neighbours) {
  const double floor = min_distance(neutral_);
  for (const int j : neighbours) {
    neighbour_.push_back(j);
    weight_.push_back(
        1.0 / std::max((neutral_[static_cast<std::size_t>(j)] - neutral_[m]).norm(), floor));
  }
  ring_begin_.push_back(neighbour_.size());
}

std::span<const int> GapFiller::ring(std::size_t m, std::size_t r) const {
  const std::size_t i = m * ring_count_ + r;
  return {neighbour_.data() + ring_begin_[i], ring_begin_[i + 1] - ring_begin_[i]};
}

std::span<const double> GapFiller::ring_weights(std::size_t m, std::size_t r) const {
  const std::size_t i = m * ring_count_ + r;
  return {weight_.data() + ring_begin_[i], ring_begin_[i + 1] - ring_begin_[i]};
}

std::size_t GapFiller::fill(std::span<Eigen::Vector3d> positions,
                            std::span<const std::uint8_t> validity) {
  const std::size_t M = neutral_.size();
  if (positions.size() != M || (!validity.empty() && validity.size() != M)) {
    throw InvalidInputError("GapFiller::fill: " + std::to_string(positions.size()) +
                            " positions and " + std::to_string(validity.size()) +
                            " validity flags for " + std::to_string(M) + " markers");
  }
  // Sources are decided before anything is written, so filled markers never feed others.
  for (std::size_t m = 0; m < M; ++m) {
    is_source_[m] = (validity.empty() || validity[m] != 0) && is_finite(positions[m]) ? 1 : 0;
  }
  std::size_t filled_count = 0;
  neutral_fallback_count_ = 0;
  for (std::size_t m = 0; m < M; ++m) {
    filled_[m] = is_source_[m] != 0 ? 0 : 1;
    if (is_source_[m] != 0) continue;
    ++filled_count;
    Eigen::Vector3d motion = Eigen::Vector3d::Zero();
    double weight_sum = 0.0;
    for (std::size_t r = 0; r < ring_count_ && weight_sum == 0.0; ++r) {
      const std::size_t begin = ring_begin_[m * ring_count_ + r];
      const std::size_t end = ring_begin_[m * ring_count_ + r + 1];
      for (std::size_t e = begin; e < end; ++e) {
        const auto j = static_cast<std::size_t>(neighbour_[e]);
        if (is_source_[j] == 0) continue;
        motion += weight_[e] * (positions[j] - neutral_[j]);
        weight_sum += weight_[e];
      }
    }
    if (weight_sum > 0.0) {
      positions[m] = neutral_[m] + motion / weight_sum;
    } else {
      positions[m] = neutral_[m];
      ++neutral_fallback_count_;
    }
  }
  return filled_count;
}

std::size_t gap_fill(std::span<const Eigen::Vector3d> neutral, std::span<Eigen::Vector3d> positions,
                     std::span<const std::uint8_t> validity, const GapFillOptions& options) {
  GapFiller filler(neutral, options);
  return filler.fill(positions, validity);
}

}  // namespace facerelay
