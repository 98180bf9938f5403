#include "core/transition_band.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>
#include <numbers>
#include <random>

#include "core/errors.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "spherical_meshes.h"
#include "test_data.h"

namespace facerelay {
namespace {

using Eigen::Vector3d;

Vector3d spherical_point(double lat, double lon) {
  return {std::cos(lat) * std::cos(lon), std::cos(lat) * std::sin(lon), std::sin(lat)};
}

// The octant triangle x, y, z as a one-triangle key mesh: key 0 = x, 1 = y, 2 = z.
KeyMeshLocator octant_locator() {
  Vertices K = Vertices::Identity(3, 3);
  Triangles T(1, 3);
  T << 0, 1, 2;
  return KeyMeshLocator(K, T);
}

std::map<int, double> weight_by_key(const BandWeights& weights) {
  std::map<int, double> result;
  for (int k = 0; k < weights.count; ++k) {
    result[weights.keys[static_cast<std::size_t>(k)].key] +=
        weights.keys[static_cast<std::size_t>(k)].weight;
  }
  return result;
}

double largest_difference(const BandWeights& a, const BandWeights& b) {
  std::map<int, double> difference = weight_by_key(a);
  for (const auto& [key, weight] : weight_by_key(b)) difference[key] -= weight;
  double largest = 0.0;
  for (const auto& [key, value] : difference) largest = std::max(largest, std::abs(value));
  return largest;
}

TEST(TransitionBand, WeightFallsLinearlyAcrossTheBandBeyondAnEdge) {
  const KeyMeshLocator locator = octant_locator();
  const double width = 0.3;
  for (int k = 1; k <= 40; ++k) {
    // Below the equator (the edge x→y) at longitude 45°: the nearest point is the edge's
    // midpoint, at angular distance d.
    const double d = 0.01 * k;
    const BandWeights weights =
        transition_band_weights(spherical_point(-d, std::numbers::pi / 4), locator, width);
    EXPECT_NEAR(weights.distance, d, 1e-14);
    if (d < width - 1e-12) {
      ASSERT_EQ(weights.vertex_class, VertexClass::band_edge) << "d = " << d;
      ASSERT_EQ(weights.count, 2);
      EXPECT_NEAR(weights.total_weight(), (width - d) / width, 1e-13);
      // The owner triangle is symmetric in x and y: equal shares.
      EXPECT_NEAR(weights.keys[0].weight, weights.keys[1].weight, 1e-14);
      EXPECT_EQ(weight_by_key(weights).count(2), 0u);
    } else if (d > width + 1e-12) {
      EXPECT_EQ(weights.vertex_class, VertexClass::unmoved) << "d = " << d;
      EXPECT_EQ(weights.count, 0);
      EXPECT_EQ(weights.total_weight(), 0.0);
    }
  }
  // Off the middle of the edge the shares follow the nearest point's position on the edge.
  const BandWeights near_x = transition_band_weights(spherical_point(-0.1, 0.2), locator, width);
  ASSERT_EQ(near_x.vertex_class, VertexClass::band_edge);
  const auto shares = weight_by_key(near_x);
  EXPECT_GT(shares.at(0), shares.at(1));
  EXPECT_NEAR(shares.at(0) + shares.at(1), (width - 0.1) / width, 1e-13);
}

TEST(TransitionBand, WeightFallsLinearlyBeyondACorner) {
  const KeyMeshLocator locator = octant_locator();
  const double width = 0.3;
  for (int k = 1; k <= 40; ++k) {
    const double d = 0.01 * k;
    // Away from x, between the continuations of the edges z→x and x→y: nearest is x.
    const Vector3d P =
        Vector3d(std::cos(d), -std::sin(d) / std::sqrt(2.0), -std::sin(d) / std::sqrt(2.0));
    const BandWeights weights = transition_band_weights(P, locator, width);
    EXPECT_NEAR(weights.distance, d, 1e-14);
    if (d < width - 1e-12) {
      ASSERT_EQ(weights.vertex_class, VertexClass::band_corner) << "d = " << d;
      ASSERT_EQ(weights.count, 1);
      EXPECT_EQ(weights.keys[0].key, 0);
      EXPECT_NEAR(weights.keys[0].weight, (width - d) / width, 1e-13);
    } else if (d > width + 1e-12) {
      EXPECT_EQ(weights.vertex_class, VertexClass::unmoved) << "d = " << d;
    }
  }
}

TEST(TransitionBand, InsidePointsKeepTheirBarycentricCoordinates) {
  const KeyMeshLocator locator = octant_locator();
  const Vector3d P = Vector3d(0.5, 0.3, 0.7).normalized();
  const BandWeights weights = transition_band_weights(P, locator, 0.3);
  ASSERT_EQ(weights.vertex_class, VertexClass::inside);
  ASSERT_EQ(weights.count, 3);
  const Vector3d expected =
      spherical_barycentric(P, Vector3d::UnitX(), Vector3d::UnitY(), Vector3d::UnitZ());
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(weights.keys[static_cast<std::size_t>(k)].key, k);
    EXPECT_NEAR(weights.keys[static_cast<std::size_t>(k)].weight, expected[k], 1e-15);
  }
  EXPECT_NEAR(weights.total_weight(), 1.0, 1e-15);
  EXPECT_EQ(weights.distance, 0.0);
}

class TransitionBandOnCap : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const test::SphereMesh key =
        test::cap(test::subdivided(test::icosahedron(), 2), Vector3d(0.3, -0.5, 0.8), 60);
    locator_ = new KeyMeshLocator(key.V, key.F);
  }
  static void TearDownTestSuite() {
    delete locator_;
    locator_ = nullptr;
  }
  static KeyMeshLocator* locator_;
};
KeyMeshLocator* TransitionBandOnCap::locator_ = nullptr;

TEST_F(TransitionBandOnCap, ClassesOfAFinerSphere) {
  const test::SphereMesh target = test::subdivided(test::icosahedron(), 4);  // 2562 vertices
  TransitionBandOptions options;  // d_ext = one mean key edge
  const double width = transition_band_width(*locator_, options);
  EXPECT_DOUBLE_EQ(width, locator_->mean_edge_angle());
  const std::vector<BandWeights> all = transition_band(target.V, *locator_, options);
  ASSERT_EQ(all.size(), static_cast<std::size_t>(target.V.rows()));
  std::map<VertexClass, int> counts;
  for (std::size_t i = 0; i < all.size(); ++i) {
    const BandWeights& w = all[i];
    const Vector3d P = target.V.row(static_cast<Eigen::Index>(i));
    ++counts[w.vertex_class];
    const auto feature = locator_->nearest_feature(P);
    ASSERT_TRUE(feature.has_value());
    switch (w.vertex_class) {
      case VertexClass::inside:
        EXPECT_TRUE(locator_->locate(P).has_value());
        EXPECT_EQ(w.count, 3);
        EXPECT_NEAR(w.total_weight(), 1.0, 1e-12);
        break;
      case VertexClass::band_edge:
      case VertexClass::band_corner:
        EXPECT_FALSE(locator_->locate(P).has_value());
        EXPECT_EQ(w.count, w.vertex_class == VertexClass::band_edge ? 2 : 1);
        EXPECT_EQ(feature->is_corner(), w.vertex_class == VertexClass::band_corner);
        EXPECT_LT(w.distance, width);
        EXPECT_NEAR(w.total_weight(), (width - w.distance) / width, 1e-12);
        break;
      case VertexClass::unmoved:
        EXPECT_FALSE(locator_->locate(P).has_value());
        EXPECT_EQ(w.count, 0);
        EXPECT_GE(w.distance, width);
        break;
    }
    for (int k = 0; k < w.count; ++k) EXPECT_GE(w.keys[static_cast<std::size_t>(k)].weight, 0.0);
  }
  std::cout << "2562 vertices: " << counts[VertexClass::inside] << " inside, "
            << counts[VertexClass::band_edge] << " band edge, " << counts[VertexClass::band_corner]
            << " band corner, " << counts[VertexClass::unmoved] << " unmoved (d_ext " << width
            << " rad)\n";
  for (VertexClass c : {VertexClass::inside, VertexClass::band_edge, VertexClass::band_corner,
                        VertexClass::unmoved}) {
    EXPECT_GT(counts[c], 0);
  }
}

TEST_F(TransitionBandOnCap, WeightsAreContinuousAcrossTheKeyMeshBoundary) {
  const double width = transition_band_width(*locator_, {});
  const Vertices& K = locator_->key_points();
  for (const auto& [ia, ib, t] : locator_->boundary_edges()) {
    const Vector3d a = K.row(ia), b = K.row(ib);
    const Vector3d outward = -a.cross(b).normalized();
    for (double s : {0.2, 0.5, 0.8}) {
      const Vector3d on_edge = ((1 - s) * a + s * b).normalized();
      const BandWeights inside =
          transition_band_weights((on_edge - 1e-9 * outward).normalized(), *locator_, width);
      const BandWeights outside =
          transition_band_weights((on_edge + 1e-9 * outward).normalized(), *locator_, width);
      ASSERT_EQ(inside.vertex_class, VertexClass::inside);
      ASSERT_EQ(outside.vertex_class, VertexClass::band_edge);
      EXPECT_LT(largest_difference(inside, outside), 1e-7);
    }
  }
}

// Whether two band vertices follow the same boundary feature, or an edge and one of its own
// corners.
bool same_or_adjacent_features(const BandWeights& a, const BandWeights& b) {
  const auto keys = [](const BandWeights& w) {
    std::vector<int> result;
    for (int k = 0; k < w.count; ++k) result.push_back(w.keys[static_cast<std::size_t>(k)].key);
    std::sort(result.begin(), result.end());
    return result;
  };
  const std::vector<int> ka = keys(a), kb = keys(b);
  if (ka == kb) return true;
  const std::vector<int>& corner = ka.size() == 1 ? ka : kb;
  const std::vector<int>& edge = ka.size() == 2 ? ka : kb;
  return corner.size() == 1 && edge.size() == 2 &&
         std::find(edge.begin(), edge.end(), corner[0]) != edge.end();
}

// Walking along the band at a fixed distance from the boundary, past the end of each edge.
// With arc_projection the weights change gradually while the nearest feature stays the same
// and where it changes from an edge to its own corner. They jump where the nearest feature
// switches between two features that do not meet (beyond a reflex corner, or a notch of the
// boundary, on the points equidistant from both): eq. (5) itself is discontinuous there.
// The paper's literal rule (dropped_negative) also jumps between an edge and its corner.
TEST_F(TransitionBandOnCap, WeightsAreContinuousAlongTheBandExceptBetweenSeparateFeatures) {
  const double width = transition_band_width(*locator_, {});
  const Vertices& K = locator_->key_points();
  // Largest step per rule: [rule][0] within one feature or between an edge and its corner,
  // [rule][1] switches between features that do not meet.
  double largest_step[2][2] = {{0.0, 0.0}, {0.0, 0.0}};
  int class_changes = 0;
  for (const auto& [ia, ib, t] : locator_->boundary_edges()) {
    const Vector3d a = K.row(ia), b = K.row(ib);
    const Vector3d outward = -a.cross(b).normalized();
    BandWeights previous[2];
    for (int k = 0; k <= 400; ++k) {
      const double s = 0.5 + 0.8 * k / 400.0;
      const Vector3d along = ((1 - s) * a + s * b).normalized();
      const Vector3d P = (std::cos(width / 2) * along + std::sin(width / 2) * outward).normalized();
      for (int rule = 0; rule < 2; ++rule) {
        const BandWeights w = transition_band_weights(
            P, *locator_, width,
            rule == 0 ? BandEdgeWeights::arc_projection : BandEdgeWeights::dropped_negative);
        const BandWeights& before = previous[rule];
        if (k > 0 && w.vertex_class != VertexClass::inside &&
            before.vertex_class != VertexClass::inside) {
          const bool is_separate = !same_or_adjacent_features(before, w);
          if (rule == 0 && w.vertex_class != before.vertex_class) ++class_changes;
          double& largest = largest_step[rule][is_separate ? 1 : 0];
          largest = std::max(largest, largest_difference(before, w));
        }
        previous[rule] = w;
      }
    }
  }
  std::cout << "largest weight step between neighbouring band samples (same or adjacent "
               "features, features that do not meet): arc_projection "
            << largest_step[0][0] << ", " << largest_step[0][1] << "; dropped_negative "
            << largest_step[1][0] << ", " << largest_step[1][1] << "; " << class_changes
            << " class changes\n";
  EXPECT_GT(class_changes, 0);
  EXPECT_LT(largest_step[0][0], 0.02);
  EXPECT_GT(largest_step[1][0], 0.05);
}

// The shipped ICT head and its 39-marker, 60-triangle key mesh, every vertex projected from
// the centroid of the skin (face, head and neck: vertices 0-11247) onto the unit sphere, the
// starting point of the spherical parameterization. The key mesh must come out a valid,
// counter-clockwise key mesh, and the narrow face area must be covered by it and its band.
TEST(TransitionBand, IctHeadRadiallyProjected) {
  const Vertices head = read_obj_vertices(test::ict_kit() / "generic_neutral_mesh.obj");
  const MarkerLayout layout = read_marker_layout(test::ict_kit() / "markers/ict39.json");
  ASSERT_EQ(layout.key_triangles.size(), 60u);
  const Eigen::RowVector3d centre = head.topRows(11248).colwise().mean();
  Vertices P = head.rowwise() - centre;
  P.rowwise().normalize();
  Vertices K(static_cast<Eigen::Index>(layout.markers.size()), 3);
  for (std::size_t m = 0; m < layout.markers.size(); ++m) {
    K.row(static_cast<Eigen::Index>(m)) = P.row(layout.markers[m].vertex);
  }
  const auto triangles = layout.key_triangle_indices();
  Triangles T(static_cast<Eigen::Index>(triangles.size()), 3);
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    T.row(static_cast<Eigen::Index>(t)) << triangles[t][0], triangles[t][1], triangles[t][2];
  }
  const KeyMeshLocator locator(K, T);  // throws on a clockwise or overlapping key triangle
  const std::vector<BandWeights> all = transition_band(P.topRows(9409), locator);
  std::map<VertexClass, int> counts;
  int narrow_unmoved = 0;
  for (std::size_t i = 0; i < all.size(); ++i) {
    ++counts[all[i].vertex_class];
    if (i <= 6705 && all[i].vertex_class == VertexClass::unmoved) ++narrow_unmoved;
  }
  std::cout << "ICT face (9409 vertices), key mesh mean edge " << locator.mean_edge_angle()
            << " rad, " << locator.boundary_edges().size()
            << " boundary edges: " << counts[VertexClass::inside] << " inside, "
            << counts[VertexClass::band_edge] << " band edge, " << counts[VertexClass::band_corner]
            << " band corner, " << counts[VertexClass::unmoved] << " unmoved (" << narrow_unmoved
            << " of them in the narrow face area)\n";
  // Each marker's own vertex follows that key point alone, with weight exactly one: inside,
  // or (a corner of the boundary that the tie-break puts outside) band_corner at distance 0.
  for (std::size_t m = 0; m < layout.markers.size(); ++m) {
    const BandWeights& w = all[static_cast<std::size_t>(layout.markers[m].vertex)];
    EXPECT_NE(w.vertex_class, VertexClass::unmoved) << layout.markers[m].name;
    EXPECT_EQ(weight_by_key(w)[static_cast<int>(m)], 1.0) << layout.markers[m].name;
    EXPECT_EQ(w.total_weight(), 1.0) << layout.markers[m].name;
  }
  EXPECT_GT(counts[VertexClass::inside], 3000);
}

TEST(TransitionBand, RejectsBadOptionsAndPoints) {
  const KeyMeshLocator locator = octant_locator();
  EXPECT_DOUBLE_EQ(transition_band_width(locator, {}), std::numbers::pi / 2);
  TransitionBandOptions options;
  options.width = 0.25;
  EXPECT_EQ(transition_band_width(locator, options), 0.25);
  options.width = -1.0;
  EXPECT_THROW(transition_band_width(locator, options), InvalidInputError);
  options.width = 0.0;
  options.width_in_key_edges = 0.0;
  EXPECT_THROW(transition_band_width(locator, options), InvalidInputError);
  options.width_in_key_edges = std::nan("");
  EXPECT_THROW(transition_band_width(locator, options), InvalidInputError);

  Vertices P(2, 3);
  P << 1, 0, 0, 0, 2, 0;
  EXPECT_THROW(transition_band(P, locator), InvalidInputError);
  P.row(1) << 0, std::nan(""), 0;
  EXPECT_THROW(transition_band(P, locator), InvalidInputError);
}

}  // namespace
}  // namespace facerelay
