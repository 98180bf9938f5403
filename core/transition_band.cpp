#include "core/transition_band.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/errors.h"

namespace facerelay {

double BandWeights::total_weight() const {
  double sum = 0.0;
  for (int k = 0; k < count; ++k) sum += keys[static_cast<std::size_t>(k)].weight;
  return sum;
}

double transition_band_width(const KeyMeshLocator& locator, const TransitionBandOptions& options) {
  const std::string who = "transition_band_width: ";
  if (!std::isfinite(options.width) || options.width < 0.0) {
    throw InvalidInputError(who + "width " + std::to_string(options.width) +
                            " must be a finite angle >= 0 (0 for the default)");
  }
  if (options.width > 0.0) return options.width;
  if (!std::isfinite(options.width_in_key_edges) || options.width_in_key_edges < 0.0) {
    throw InvalidInputError(who + "width_in_key_edges " +
                            std::to_string(options.width_in_key_edges) +
                            " must be finite and >= 0");
  }
  const double width = options.width_in_key_edges * locator.mean_edge_angle();
  if (!(width > 0.0)) {
    throw InvalidInputError(who + "width_in_key_edges " +
                            std::to_string(options.width_in_key_edges) + " times mean key edge " +
                            std::to_string(locator.mean_edge_angle()) + " rad gives no band");
  }
  return width;
}

BandWeights transition_band_weights(const Eigen::Vector3d& P, const KeyMeshLocator& locator,
                                    double width, BandEdgeWeights edge_weights) {
  BandWeights result;
  const Triangles& T = locator.triangles();
  if (const auto location = locator.locate(P)) {
    result.vertex_class = VertexClass::inside;
    result.count = 3;
    for (int k = 0; k < 3; ++k) {
      result.keys[static_cast<std::size_t>(k)] = {T(location->triangle, k),
                                                  location->barycentric[k]};
    }
    return result;
  }
  const auto feature = locator.nearest_feature(P);
  if (!feature) return result;
  result.distance = feature->distance;
  if (!(feature->distance < width)) return result;
  const double falloff = (width - feature->distance) / width;

  if (feature->is_corner()) {
    result.vertex_class = VertexClass::band_corner;
    result.count = 1;
    result.keys[0] = {feature->corners[0], falloff};
    return result;
  }
  result.vertex_class = VertexClass::band_edge;
  result.count = 2;
  std::array<double, 2> weights = feature->weights;
  if (edge_weights == BandEdgeWeights::dropped_negative) {
    const Vertices& K = locator.key_points();
    const int t = feature->triangle;
    const Eigen::Vector3d coordinates = spherical_barycentric(
        P, K.row(T(t, 0)).transpose(), K.row(T(t, 1)).transpose(), K.row(T(t, 2)).transpose());
    for (std::size_t e = 0; e < 2; ++e) {
      for (int k = 0; k < 3; ++k) {
        if (T(t, k) == feature->corners[e]) weights[e] = std::max(coordinates[k], 0.0);
      }
    }
    const double sum = weights[0] + weights[1];
    // Both clamped away only far beyond the edge's ends; the arc weights are the limit.
    weights = sum > 0.0 ? std::array{weights[0] / sum, weights[1] / sum} : feature->weights;
  }
  for (std::size_t e = 0; e < 2; ++e) {
    result.keys[e] = {feature->corners[e], weights[e] * falloff};
  }
  return result;
}

std::vector<BandWeights> transition_band(const Vertices& P, const KeyMeshLocator& locator,
                                         const TransitionBandOptions& options) {
  const double width = transition_band_width(locator, options);
  std::vector<BandWeights> result(static_cast<std::size_t>(P.rows()));
  for (Eigen::Index i = 0; i < P.rows(); ++i) {
    const double norm = P.row(i).norm();
    if (!std::isfinite(norm) || std::abs(norm - 1.0) > 1e-6) {
      throw InvalidInputError("transition_band: vertex " + std::to_string(i) + " has norm " +
                              std::to_string(norm) + ", expected a unit vector");
    }
    result[static_cast<std::size_t>(i)] =
        transition_band_weights(P.row(i).transpose(), locator, width, options.edge_weights);
  }
  return result;
}

}  // namespace facerelay
