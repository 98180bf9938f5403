#include "core/lip_line.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "core/errors.h"
#include "core/marker_layout.h"
#include "core/mesh_topology.h"
#include "core/obj.h"
#include "test_data.h"

namespace facerelay {
namespace {

/// A flat grid in the z = 0 plane, x in [-hx, hx], y in [-hy, hy], unit spacing,
/// counter-clockwise seen from +z.
struct Grid {
  Vertices V;
  Triangles F;
  int hx, hy;
  int at(int x, int y) const { return (y + hy) * (2 * hx + 1) + (x + hx); }
};

Grid grid(int hx, int hy) {
  Grid g{Vertices(), Triangles(), hx, hy};
  const int nx = 2 * hx + 1, ny = 2 * hy + 1;
  g.V.resize(nx * ny, 3);
  for (int y = -hy; y <= hy; ++y)
    for (int x = -hx; x <= hx; ++x) g.V.row(g.at(x, y)) << x, y, 0.0;
  std::vector<std::array<int, 3>> tris;
  for (int y = -hy; y < hy; ++y) {
    for (int x = -hx; x < hx; ++x) {
      const int a = g.at(x, y), b = g.at(x + 1, y), c = g.at(x + 1, y + 1), d = g.at(x, y + 1);
      tris.push_back({a, b, c});
      tris.push_back({a, c, d});
    }
  }
  g.F.resize(static_cast<Eigen::Index>(tris.size()), 3);
  for (std::size_t i = 0; i < tris.size(); ++i)
    g.F.row(static_cast<Eigen::Index>(i)) << tris[i][0], tris[i][1], tris[i][2];
  return g;
}

TEST(LipLine, DijkstraOnAStitchedStripFindsTheMiddleRow) {
  const Grid g = grid(5, 3);
  const auto adj = vertex_adjacency(g.F, static_cast<std::size_t>(g.V.rows()));
  const auto path = shortest_path(g.V, adj, g.at(-3, 0), g.at(3, 0));
  ASSERT_EQ(path.size(), 7u);
  for (int i = 0; i < 7; ++i) EXPECT_EQ(path[static_cast<std::size_t>(i)], g.at(i - 3, 0));
}

/// The grid folded into a valley along an arched seam from (-3, 0) diagonally up to
/// y = 2, across and down to (3, 0): every vertex is lifted by its distance (in the
/// plane) to the seam, so both sides rise at 45 degrees and the seam is a right-angle
/// concave crease, as where two lips meet. The straight row y = 0 is far shorter.
std::vector<std::array<int, 2>> fold_along_arched_seam(Grid& g) {
  std::vector<std::array<int, 2>> seam = {{-3, 0}, {-2, 1}};
  for (int x = -1; x <= 3; ++x) seam.push_back({x, 2});
  for (int y = 1; y >= 0; --y) seam.push_back({3, y});
  const auto distance_to_segment = [](double px, double py, double ax, double ay, double bx,
                                      double by) {
    const double dx = bx - ax, dy = by - ay;
    const double t = std::clamp(((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0);
    return std::hypot(px - ax - t * dx, py - ay - t * dy);
  };
  for (Eigen::Index v = 0; v < g.V.rows(); ++v) {
    double d = 1e9;
    for (std::size_t i = 1; i < seam.size(); ++i) {
      d = std::min(d, distance_to_segment(g.V(v, 0), g.V(v, 1), seam[i - 1][0], seam[i - 1][1],
                                          seam[i][0], seam[i][1]));
    }
    g.V(v, 2) = d;
  }
  return seam;
}

TEST(LipLine, DijkstraOnAStitchedStripFindsTheCreaseWhereTheLipsMeet) {
  Grid g = grid(5, 4);
  const auto seam = fold_along_arched_seam(g);
  const auto adj = vertex_adjacency(g.F, static_cast<std::size_t>(g.V.rows()));
  // Plain length cuts across the fold, well inside the U.
  const auto euclidean = shortest_path(g.V, adj, g.at(-3, 0), g.at(3, 0));
  EXPECT_EQ(std::count(euclidean.begin(), euclidean.end(), g.at(0, 2)), 0);
  // The crease cost keeps to the seam, vertex by vertex.
  const auto cost = crease_edge_costs(g.V, g.F, adj);
  ASSERT_EQ(cost.size(), adj.neighbours.size());
  const auto path = shortest_path(g.V, adj, g.at(-3, 0), g.at(3, 0), {}, cost);
  ASSERT_EQ(path.size(), seam.size());
  for (std::size_t i = 0; i < seam.size(); ++i)
    EXPECT_EQ(path[i], g.at(seam[i][0], seam[i][1])) << i;
  // A seam edge (a right-angle valley) costs half its length; a flat edge, or one across
  // a ridge, its full length; each edge the same from both ends.
  const auto cost_of = [&](int a, int b) {
    const auto ring = adj.of(static_cast<std::size_t>(a));
    const auto k = static_cast<std::size_t>(std::find(ring.begin(), ring.end(), b) - ring.begin());
    return cost[static_cast<std::size_t>(adj.offsets[static_cast<std::size_t>(a)]) + k];
  };
  EXPECT_NEAR(cost_of(g.at(0, 2), g.at(1, 2)), 0.5, 1e-12);
  EXPECT_NEAR(cost_of(g.at(1, 2), g.at(0, 2)), 0.5, 1e-12);
  EXPECT_NEAR(cost_of(g.at(0, 3), g.at(1, 3)), 1.0, 1e-12);  // on the plane slope above the seam
  const Grid flat = grid(2, 2);
  const auto flat_adj = vertex_adjacency(flat.F, static_cast<std::size_t>(flat.V.rows()));
  const auto flat_cost = crease_edge_costs(flat.V, flat.F, flat_adj);
  for (std::size_t v = 0; v < flat_adj.vertex_count(); ++v) {
    const auto ring = flat_adj.of(v);
    for (std::size_t k = 0; k < ring.size(); ++k) {
      EXPECT_NEAR(flat_cost[static_cast<std::size_t>(flat_adj.offsets[v]) + k],
                  (flat.V.row(static_cast<Eigen::Index>(v)) - flat.V.row(ring[k])).norm(), 1e-12);
    }
  }
  EXPECT_THROW(crease_edge_costs(g.V, g.F, adj, 0.0), InvalidInputError);
  EXPECT_THROW(shortest_path(g.V, adj, 0, 1, {}, std::span<const double>(cost).first(3)),
               InvalidInputError);
}

TEST(LipLine, CutFollowsTheCreaseOfAFoldedStrip) {
  Grid g = grid(5, 4);
  const auto seam = fold_along_arched_seam(g);
  const int upper_key = g.at(0, 4);
  const MouthCut cut = cut_stitched_mouth(g.V, g.F, {g.at(-3, 0), g.at(3, 0)}, upper_key);
  ASSERT_EQ(cut.line.upper.size(), seam.size());
  for (std::size_t i = 0; i < seam.size(); ++i)
    EXPECT_EQ(cut.line.upper[i], g.at(seam[i][0], seam[i][1]));
  EXPECT_TRUE(is_edge_manifold(cut.F));
  const auto adj = vertex_adjacency(cut.F, static_cast<std::size_t>(cut.V.rows()));
  const auto sides = lip_sides(cut.V, adj, cut.line);
  // Under the arch is the lower lip, above it the upper one.
  for (int x = -2; x <= 2; ++x) {
    for (int y = 0; y <= 1; ++y) {
      const int v = g.at(x, y);
      if (std::find(cut.line.upper.begin(), cut.line.upper.end(), v) != cut.line.upper.end())
        continue;
      EXPECT_EQ(sides[static_cast<std::size_t>(v)], LipSide::Lower) << x << ", " << y;
    }
    for (int y = 3; y <= 4; ++y)
      EXPECT_EQ(sides[static_cast<std::size_t>(g.at(x, y))], LipSide::Upper) << x << ", " << y;
  }
}

TEST(LipLine, ShortestPathIsEmptyWhenBlocked) {
  const Grid g = grid(3, 1);
  const auto adj = vertex_adjacency(g.F, static_cast<std::size_t>(g.V.rows()));
  std::vector<std::uint8_t> blocked(static_cast<std::size_t>(g.V.rows()), 0);
  for (int y = -1; y <= 1; ++y) blocked[static_cast<std::size_t>(g.at(0, y))] = 1;  // a wall
  EXPECT_TRUE(shortest_path(g.V, adj, g.at(-3, 0), g.at(3, 0), blocked).empty());
  EXPECT_THROW(shortest_path(g.V, adj, -1, 0), InvalidInputError);
}

TEST(LipLine, CutOpensAStitchedMouthAndClassifiesBothLips) {
  const Grid g = grid(5, 3);
  const int upper_key = g.at(0, 2);
  const MouthCut cut = cut_stitched_mouth(g.V, g.F, {g.at(-3, 0), g.at(3, 0)}, upper_key);
  // Five interior path vertices, duplicated.
  ASSERT_EQ(cut.V.rows(), g.V.rows() + 5);
  ASSERT_EQ(cut.line.upper.size(), 7u);
  for (int i = 1; i < 6; ++i) {
    EXPECT_EQ(cut.line.upper[static_cast<std::size_t>(i)], g.at(i - 3, 0));
    EXPECT_EQ(
        cut.source_vertex[static_cast<std::size_t>(cut.line.lower[static_cast<std::size_t>(i)])],
        g.at(i - 3, 0));
  }
  // The cut surface has a second boundary loop: the slit between the lips.
  EXPECT_EQ(boundary_loops(cut.F).size(), 2u);
  EXPECT_TRUE(is_edge_manifold(cut.F));
  // Faces below the line use the copies, faces above the originals.
  for (int f = 0; f < cut.F.rows(); ++f) {
    double cy = 0.0;
    for (int k = 0; k < 3; ++k) cy += cut.V(cut.F(f, k), 1) / 3.0;
    for (int k = 0; k < 3; ++k) {
      const int v = cut.F(f, k);
      const bool is_copy = v >= g.V.rows();
      if (cy < 0 && std::abs(cut.V(v, 1)) < 1e-12 && std::abs(cut.V(v, 0)) < 3) {
        EXPECT_TRUE(is_copy) << f;
      }
      if (cy > 0) {
        EXPECT_FALSE(is_copy) << f;
      }
    }
  }
  const auto adj = vertex_adjacency(cut.F, static_cast<std::size_t>(cut.V.rows()));
  const auto sides = lip_sides(cut.V, adj, cut.line);
  for (int v = 0; v < cut.V.rows(); ++v) {
    const double x = cut.V(v, 0), y = cut.V(v, 1);
    if (std::abs(x) >= 3) continue;  // beyond the corners either side is a shortest path
    const bool is_copy = v >= g.V.rows();
    const LipSide expected = (y < 0 || is_copy) ? LipSide::Lower : LipSide::Upper;
    EXPECT_EQ(sides[static_cast<std::size_t>(v)], expected)
        << "vertex " << v << " at " << x << ", " << y;
  }
}

TEST(LipLine, CutRejectsAPathWithoutInterior) {
  const Grid g = grid(2, 2);
  EXPECT_THROW(cut_stitched_mouth(g.V, g.F, {g.at(0, 0), g.at(1, 0)}, g.at(0, 2)),
               InvalidInputError);
}

/// The ICT head as it comes and a stitched variant of it, shared by the tests below.
class IctMouth : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const PolygonMesh head = read_obj(test::data_path("ict-facekit/generic_neutral_mesh.obj"));
    const MarkerLayout layout =
        read_marker_layout(test::data_path("ict-facekit/markers/ict39.json"));
    auto& s = *(state_ = new State);
    s.V = head.V;
    // The skin part (0-14061) triangulated; mouth socket and eye sockets block paths.
    PolygonMesh skin;
    skin.V = head.V;
    for (std::size_t f = 0; f < head.face_count(); ++f) {
      const auto c = head.face(f);
      if (*std::max_element(c.begin(), c.end()) <= 14061) skin.add_face(c);
    }
    s.F = triangulate(skin).F;
    s.blocked.assign(static_cast<std::size_t>(head.V.rows()), 0);
    for (int v = 11248; v < head.V.rows(); ++v) s.blocked[static_cast<std::size_t>(v)] = 1;
    s.corners = {layout.markers[static_cast<std::size_t>(layout.marker_index("MOUTH_R"))].vertex,
                 layout.markers[static_cast<std::size_t>(layout.marker_index("MOUTH_L"))].vertex};
    s.upper_key = layout.markers[static_cast<std::size_t>(layout.marker_index("UL_C"))].vertex;
    for (const auto& m : layout.markers) s.marker_vertex[m.name] = m.vertex;
    for (const auto& n : layout.upper_lip) s.upper_keys.push_back(s.marker_vertex.at(n));
  }
  static void TearDownTestSuite() { delete state_; }

  struct State {
    Vertices V;
    Triangles F;
    std::vector<std::uint8_t> blocked;
    std::array<int, 2> corners{};
    int upper_key = -1;
    std::map<std::string, int> marker_vertex;
    std::vector<int> upper_keys;
  };
  static State* state_;
};
IctMouth::State* IctMouth::state_ = nullptr;

TEST_F(IctMouth, OpenMouthLipLineIsTheMouthBoundary) {
  const auto& s = *state_;
  const LipLine line = open_mouth_lip_line(s.V, s.F, s.corners, s.upper_key, s.blocked);
  EXPECT_EQ(line.upper.size() + line.lower.size(), 74u + 2u);  // corners on both arcs
  EXPECT_EQ(line.upper.front(), line.lower.front());
  EXPECT_EQ(line.upper.back(), line.lower.back());
  // The upper arc lies above the lower one at the centre of the mouth.
  double upper_y = -1e9, lower_y = 1e9;
  for (const int v : line.upper)
    if (std::abs(s.V(v, 0)) < 0.3) upper_y = std::max(upper_y, s.V(v, 1));
  for (const int v : line.lower)
    if (std::abs(s.V(v, 0)) < 0.3) lower_y = std::min(lower_y, s.V(v, 1));
  EXPECT_GT(upper_y, lower_y);
}

TEST_F(IctMouth, OpenMouthClassificationPutsEveryLipVertexOnItsLip) {
  const auto& s = *state_;
  const LipLine line = open_mouth_lip_line(s.V, s.F, s.corners, s.upper_key, s.blocked);
  const auto adj = vertex_adjacency(s.F, static_cast<std::size_t>(s.V.rows()));
  const auto sides = lip_sides(s.V, adj, line, s.blocked);
  const auto side_of = [&](int v) { return sides[static_cast<std::size_t>(v)]; };
  for (const int v : line.upper) {
    if (v != line.upper.front() && v != line.upper.back()) {
      EXPECT_EQ(side_of(v), LipSide::Upper) << v;
    }
  }
  for (const int v : line.lower) {
    if (v != line.lower.front() && v != line.lower.back()) {
      EXPECT_EQ(side_of(v), LipSide::Lower) << v;
    }
  }
  for (const char* n : {"UL_R", "UL_C", "UL_L", "NOSE_TIP", "NASOLAB_R", "NASOLAB_L", "FH_C"})
    EXPECT_EQ(side_of(s.marker_vertex.at(n)), LipSide::Upper) << n;
  for (const char* n : {"LL_R", "LL_C", "LL_L", "MENTOLAB", "CHIN_C"})
    EXPECT_EQ(side_of(s.marker_vertex.at(n)), LipSide::Lower) << n;
  // The inner lip centre vertices of SPEC.md's lip-gap measure.
  EXPECT_EQ(side_of(5533), LipSide::Upper);
  EXPECT_EQ(side_of(5517), LipSide::Lower);
  // Between the corners, a face vertex is on the lip on its side of the mouth line.
  const double xr = s.V(s.corners[0], 0), xl = s.V(s.corners[1], 0);
  int checked = 0;
  for (int v = 0; v <= 11247; ++v) {
    const double x = s.V(v, 0), y = s.V(v, 1), z = s.V(v, 2);
    if (x < xr + 0.5 || x > xl - 0.5 || z < 9.0)
      continue;  // front of the face, away from the corners
    if (y > -2.6 && y < -1.0) {
      EXPECT_EQ(side_of(v), LipSide::Upper) << v;
      ++checked;
    }
    if (y < -4.2 && y > -6.0) {
      EXPECT_EQ(side_of(v), LipSide::Lower) << v;
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
}

TEST_F(IctMouth, StitchedMouthCutGivesTheSameClassification) {
  const auto& s = *state_;
  const LipLine open = open_mouth_lip_line(s.V, s.F, s.corners, s.upper_key, s.blocked);
  const auto adj = vertex_adjacency(s.F, static_cast<std::size_t>(s.V.rows()));
  const auto open_sides = lip_sides(s.V, adj, open, s.blocked);

  // The stitched variant: drop the mouth socket, zip the mouth boundary's arcs pairwise
  // (split into halves of equal length), each lower vertex merged into its upper partner.
  std::vector<int> loop = open.upper;
  for (auto it = open.lower.rbegin() + 1; it + 1 != open.lower.rend(); ++it) loop.push_back(*it);
  ASSERT_EQ(loop.size(), 74u);
  const std::size_t half = loop.size() / 2;
  std::map<int, int> merge;
  for (std::size_t i = 1; i < half; ++i) merge[loop[loop.size() - i]] = loop[i];
  Vertices V = s.V;
  std::vector<std::array<int, 3>> tris;
  for (int f = 0; f < s.F.rows(); ++f) {
    std::array<int, 3> c{s.F(f, 0), s.F(f, 1), s.F(f, 2)};
    if (std::any_of(c.begin(), c.end(), [](int v) { return v >= 11248 && v <= 13293; })) continue;
    for (auto& v : c)
      if (auto it = merge.find(v); it != merge.end()) v = it->second;
    tris.push_back(c);
  }
  for (const auto& [lower, upper] : merge) V.row(upper) = 0.5 * (s.V.row(upper) + s.V.row(lower));
  Triangles F(static_cast<Eigen::Index>(tris.size()), 3);
  for (std::size_t i = 0; i < tris.size(); ++i)
    F.row(static_cast<Eigen::Index>(i)) << tris[i][0], tris[i][1], tris[i][2];
  ASSERT_TRUE(is_edge_manifold(F));

  std::vector<std::uint8_t> eye_sockets(static_cast<std::size_t>(V.rows()), 0);
  for (int v = 13294; v < V.rows(); ++v) eye_sockets[static_cast<std::size_t>(v)] = 1;
  const MouthCut cut = cut_stitched_mouth(V, F, s.corners, s.upper_key, eye_sockets);
  std::vector<std::uint8_t> cut_blocked(static_cast<std::size_t>(cut.V.rows()), 0);
  std::copy(eye_sockets.begin(), eye_sockets.end(), cut_blocked.begin());
  const auto cut_adj = vertex_adjacency(cut.F, static_cast<std::size_t>(cut.V.rows()));
  const auto cut_sides = lip_sides(cut.V, cut_adj, cut.line, cut_blocked);

  // Compare where the lips' key points can reach: every face vertex both surfaces keep
  // within a mouth width of the mouth centre and between the corners (beyond them,
  // either lip is a shortest path and the walls decide), but for the lip lines
  // themselves (the stitched seam is one line of shared vertices) and the corners'
  // immediate surround, where the two lines (the boundary from its corner vertices, and
  // the path that reaches the seam from the corner markers) differ by a vertex or two.
  const Eigen::RowVector3d c0 = s.V.row(s.corners[0]), c1 = s.V.row(s.corners[1]);
  const Eigen::RowVector3d centre = 0.5 * (c0 + c1);
  const double width = (c0 - c1).norm();
  const auto is_mouth_region = [&](int v) {
    const double t = (s.V.row(v) - c0).dot(c1 - c0) / (width * width);
    return (s.V.row(v) - centre).norm() <= width && t > 0.0 && t < 1.0;
  };
  const auto near_corner = [&](int v) {
    for (const int c : {s.corners[0], s.corners[1], open.upper.front(), open.upper.back()}) {
      if ((s.V.row(v) - s.V.row(c)).norm() < 0.3) return true;
    }
    return false;
  };
  // The cut keeps to the seam: over the middle 80% of the mouth's width every path
  // vertex is a seam vertex or one of its neighbours, never one on a lip in front of it
  // (where plain edge length led the path, three rings down the lower lip). It takes the
  // seam strip's lower edge, the crease where the lower lip turns into the strip: the
  // seam itself, midway between arcs about 1.1 cm apart, is almost flat (9 degrees).
  std::set<int> seam(loop.begin(), loop.begin() + static_cast<std::ptrdiff_t>(half) + 1);
  const auto near_seam = [&](int v) {
    if (seam.count(v)) return true;
    for (const int u : adj.of(static_cast<std::size_t>(v))) {
      if (seam.count(u) || merge.count(u)) return true;
    }
    return false;
  };
  int off_seam = 0;
  for (const int v : cut.line.upper) {
    const int source = cut.source_vertex[static_cast<std::size_t>(v)];
    const double t = (s.V.row(source) - c0).dot(c1 - c0) / (width * width);
    if (t > 0.1 && t < 0.9 && !near_seam(source)) ++off_seam;
  }
  EXPECT_EQ(off_seam, 0);

  std::set<int> on_lines(open.upper.begin(), open.upper.end());
  on_lines.insert(open.lower.begin(), open.lower.end());
  for (const int v : cut.line.upper)
    on_lines.insert(cut.source_vertex[static_cast<std::size_t>(v)]);
  int compared = 0, differ = 0;
  for (int v = 0; v <= 11247; ++v) {
    if (merge.count(v) || on_lines.count(v) || !is_mouth_region(v) || near_corner(v)) continue;
    ++compared;
    if (open_sides[static_cast<std::size_t>(v)] != cut_sides[static_cast<std::size_t>(v)]) ++differ;
  }
  EXPECT_GT(compared, 1500);
  EXPECT_EQ(differ, 0);
}

}  // namespace
}  // namespace facerelay
