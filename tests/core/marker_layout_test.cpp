#include "core/marker_layout.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "core/errors.h"
#include "core/obj.h"
#include "test_data.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t ict_vertex_count = 26719;

MarkerLayout ict39() { return read_marker_layout(test::ict_kit() / "markers" / "ict39.json"); }
MarkerLayout animface41() { return read_marker_layout(test::ict_kit() / "markers" / "animface41.json"); }

TEST(MarkerLayout, Ict39HasItsMarkersKeyMeshAndRoles) {
  const MarkerLayout layout = ict39();
  EXPECT_EQ(layout.name, "ict39");
  EXPECT_EQ(layout.units, Units::Centimetres);
  EXPECT_NE(layout.topology.find("26719"), std::string::npos);
  ASSERT_EQ(layout.markers.size(), 39u);
  EXPECT_EQ(layout.markers[0].name, "FH_R");
  EXPECT_EQ(layout.markers[0].vertex, 348);
  EXPECT_EQ(layout.key_triangles.size(), 60u);
  EXPECT_EQ(layout.rigid.size(), 6u);
  EXPECT_EQ(layout.mouth_corners[0], "MOUTH_R");
  EXPECT_EQ(layout.mouth_corners[1], "MOUTH_L");
  EXPECT_EQ(layout.upper_lip, (std::vector<std::string>{"UL_R", "UL_C", "UL_L"}));
  EXPECT_EQ(layout.lower_lip, (std::vector<std::string>{"LL_L", "LL_C", "LL_R"}));
  EXPECT_NO_THROW(layout.check(ict_vertex_count));

  EXPECT_EQ(layout.marker_index("FH_R"), 0);
  EXPECT_EQ(layout.marker_index("FH_C"), 1);
  EXPECT_EQ(layout.marker_index("NOT_A_MARKER"), -1);
  const auto triangles = layout.key_triangle_indices();
  ASSERT_EQ(triangles.size(), 60u);
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    for (std::size_t k = 0; k < 3; ++k) {
      EXPECT_EQ(layout.markers[static_cast<std::size_t>(triangles[t][k])].name, layout.key_triangles[t][k]);
    }
  }
  const auto rigid = layout.indices(layout.rigid);
  EXPECT_EQ(rigid, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_THROW(layout.indices({"FH_R", "NOPE"}), InvalidInputError);
}

TEST(MarkerLayout, Animface41HasNoKeyMesh) {
  const MarkerLayout layout = animface41();
  EXPECT_EQ(layout.name, "animface41");
  EXPECT_EQ(layout.markers.size(), 41u);
  EXPECT_TRUE(layout.key_triangles.empty());
  EXPECT_TRUE(layout.key_triangle_indices().empty());
  EXPECT_EQ(layout.rigid.size(), 4u);
  EXPECT_EQ(layout.mouth_corners[0], "Mouth_Rend");
  EXPECT_EQ(layout.mouth_corners[1], "Mouth_Lend");
  EXPECT_EQ(layout.upper_lip.size(), 3u);
  EXPECT_EQ(layout.lower_lip.size(), 3u);
  EXPECT_EQ(layout.markers[0].name, "Chin");
  EXPECT_EQ(layout.markers[0].vertex, 968);
  EXPECT_NO_THROW(layout.check(ict_vertex_count));
}

class LayoutFiles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("facerelay_layout_test_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  static fs::path write(const std::string& name, const std::string& text) {
    const fs::path path = dir_ / name;
    std::ofstream(path, std::ios::binary) << text;
    return path;
  }

  static inline fs::path dir_;
};

/// A valid small layout with `replace` substituted for `part` (which must occur).
std::string small_layout(const std::string& part = "", const std::string& replace = "") {
  std::string text = R"({
 "layout": "small", "topology": "test", "units": "cm",
 "markers": [{"name": "A", "vertex": 0}, {"name": "B", "vertex": 1},
             {"name": "C", "vertex": 2}, {"name": "D", "vertex": 3, "extra": 1.5}],
 "key_triangles": [["A", "B", "C"], ["A", "C", "D"]],
 "rigid": ["A", "B"], "mouth_corners": ["C", "D"], "upper_lip": ["A"], "lower_lip": ["B"],
 "note": "ignored"
})";
  if (!part.empty()) {
    const std::size_t at = text.find(part);
    if (at == std::string::npos) throw std::logic_error("small_layout: no '" + part + "'");
    text.replace(at, part.size(), replace);
  }
  return text;
}

TEST_F(LayoutFiles, SmallLayoutReads) {
  const MarkerLayout layout = read_marker_layout(write("small.json", small_layout()));
  EXPECT_EQ(layout.markers.size(), 4u);
  EXPECT_EQ(layout.key_triangles.size(), 2u);
  EXPECT_NO_THROW(layout.check(4));
}

TEST_F(LayoutFiles, UnitsAreReadByNameAndWrittenAsTheSymbol) {
  const MarkerLayout mm =
      read_marker_layout(write("mm.json", small_layout(R"("cm")", R"("Millimetres")")));
  EXPECT_EQ(mm.units, Units::Millimetres);
  EXPECT_EQ(read_marker_layout(write("m.json", small_layout(R"("cm")", R"("m")"))).units,
            Units::Metres);
  const fs::path copy = dir_ / "mm_copy.json";
  write_marker_layout(copy, mm);
  const std::string text = [&] {
    std::ifstream in(copy);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }();
  EXPECT_NE(text.find(R"("units": "mm")"), std::string::npos) << text;
  EXPECT_EQ(read_marker_layout(copy).units, Units::Millimetres);
}

TEST_F(LayoutFiles, MalformedLayoutsAreRejectedNamingFileAndField) {
  struct Case {
    std::string label;
    std::string text;
    std::vector<std::string> message_parts;
  };
  const std::vector<Case> cases = {
      {"bad_json", small_layout(R"("units": "cm",)", R"("units": "cm")"), {"bad JSON", "parse_error"}},
      {"top_array", "[1, 2]", {"top level"}},
      {"no_markers", small_layout(R"("markers")", R"("makers")"), {"markers", "missing"}},
      {"no_name", small_layout(R"({"name": "B", "vertex": 1})", R"({"vertex": 1})"), {"markers[1]", "name", "missing"}},
      {"no_vertex", small_layout(R"({"name": "B", "vertex": 1})", R"({"name": "B"})"), {"markers[1].vertex", "missing"}},
      {"float_vertex", small_layout(R"("vertex": 1})", R"("vertex": 1.5})"), {"markers[1].vertex", "integer", "1.5"}},
      {"string_vertex", small_layout(R"("vertex": 1})", R"("vertex": "1"})"), {"markers[1].vertex", "integer"}},
      {"negative_vertex", small_layout(R"("vertex": 1})", R"("vertex": -1})"), {"markers[1].vertex", "-1"}},
      {"duplicate_name", small_layout(R"("name": "B")", R"("name": "A")"), {"markers[1].name", "duplicate", "'A'"}},
      {"duplicate_vertex", small_layout(R"("vertex": 1})", R"("vertex": 0})"), {"markers[1].vertex", "vertex 0", "'A'"}},
      {"triangle_unknown", small_layout(R"(["A", "C", "D"])", R"(["A", "C", "E"])"), {"key_triangles[1][2]", "unknown marker 'E'"}},
      {"triangle_repeat", small_layout(R"(["A", "C", "D"])", R"(["A", "C", "A"])"), {"key_triangles[1][2]", "repeated"}},
      {"triangle_size", small_layout(R"(["A", "C", "D"])", R"(["A", "C"])"), {"key_triangles[1]", "three"}},
      {"rigid_unknown", small_layout(R"("rigid": ["A", "B"])", R"("rigid": ["A", "X"])"), {"rigid[1]", "unknown marker 'X'"}},
      {"lip_unknown", small_layout(R"("lower_lip": ["B"])", R"("lower_lip": ["Q"])"), {"lower_lip[0]", "'Q'"}},
      {"corners_three", small_layout(R"(["C", "D"])", R"(["C", "D", "A"])"), {"mouth_corners", "two"}},
      {"corners_one", small_layout(R"(["C", "D"])", R"(["C"])"), {"mouth_corners", "two"}},
      {"corner_unknown", small_layout(R"(["C", "D"])", R"(["C", "Z"])"), {"mouth_corners[1]", "'Z'"}},
      {"no_rigid", small_layout(R"("rigid": ["A", "B"],)", ""), {"rigid", "missing"}},
      {"bad_units", small_layout(R"("units": "cm")", R"("units": "inch")"), {"units", "inch"}},
  };
  for (const Case& c : cases) {
    const fs::path path = write(c.label + ".json", c.text);
    try {
      read_marker_layout(path);
      ADD_FAILURE() << c.label << ": no exception";
    } catch (const InvalidInputError& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find(c.label + ".json"), std::string::npos) << c.label << ": " << message;
      for (const auto& part : c.message_parts) {
        EXPECT_NE(message.find(part), std::string::npos)
            << c.label << ": '" << message << "' lacks '" << part << "'";
      }
    }
  }
}

TEST_F(LayoutFiles, MissingFileIsIoError) {
  EXPECT_THROW(read_marker_layout(dir_ / "missing.json"), IoError);
}

TEST(MarkerLayout, CheckRejectsVerticesOutsideTheMesh) {
  MarkerLayout layout = ict39();
  EXPECT_NO_THROW(layout.check(ict_vertex_count));
  layout.markers[3].vertex = static_cast<int>(ict_vertex_count);
  try {
    layout.check(ict_vertex_count);
    FAIL() << "no exception";
  } catch (const InvalidInputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("markers[3].vertex"), std::string::npos) << message;
    EXPECT_NE(message.find("26719"), std::string::npos) << message;
  }
  layout.markers[3].vertex = -2;
  EXPECT_THROW(layout.check(ict_vertex_count), InvalidInputError);
  layout = ict39();
  layout.upper_lip.push_back("NOT_A_MARKER");
  EXPECT_THROW(layout.check(ict_vertex_count), InvalidInputError);
  EXPECT_THROW(ict39().check(5000), InvalidInputError);  // ict39 reaches beyond vertex 5000
}

void expect_equal(const MarkerLayout& a, const MarkerLayout& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.topology, b.topology);
  EXPECT_EQ(a.units, b.units);
  ASSERT_EQ(a.markers.size(), b.markers.size());
  for (std::size_t i = 0; i < a.markers.size(); ++i) {
    EXPECT_EQ(a.markers[i].name, b.markers[i].name);
    EXPECT_EQ(a.markers[i].vertex, b.markers[i].vertex);
  }
  EXPECT_EQ(a.key_triangles, b.key_triangles);
  EXPECT_EQ(a.rigid, b.rigid);
  EXPECT_EQ(a.mouth_corners, b.mouth_corners);
  EXPECT_EQ(a.upper_lip, b.upper_lip);
  EXPECT_EQ(a.lower_lip, b.lower_lip);
}

TEST_F(LayoutFiles, WriteReadRoundTrip) {
  for (const MarkerLayout& layout : {ict39(), animface41()}) {
    const fs::path path = dir_ / (layout.name + "_copy.json");
    write_marker_layout(path, layout);
    expect_equal(read_marker_layout(path), layout);
  }
}

// ---------------------------------------------------------------------------------------
// The ict39 key mesh as a surface.

using Edge = std::pair<int, int>;

std::map<Edge, int> directed_edges(const std::vector<std::array<int, 3>>& triangles) {
  std::map<Edge, int> count;
  for (const auto& t : triangles) {
    for (std::size_t k = 0; k < 3; ++k) ++count[{t[k], t[(k + 1) % 3]}];
  }
  return count;
}

TEST(MarkerLayout, Ict39KeyTrianglesFormAnOrientedEdgeManifold) {
  const MarkerLayout layout = ict39();
  const auto triangles = layout.key_triangle_indices();
  const auto directed = directed_edges(triangles);
  // Consistently oriented: each directed edge once, so an undirected edge is used by at
  // most two triangles, and when by two, in opposite directions.
  std::map<Edge, int> undirected;
  for (const auto& [edge, count] : directed) {
    EXPECT_EQ(count, 1) << layout.markers[static_cast<std::size_t>(edge.first)].name << " -> "
                        << layout.markers[static_cast<std::size_t>(edge.second)].name;
    ++undirected[{std::min(edge.first, edge.second), std::max(edge.first, edge.second)}];
  }
  for (const auto& [edge, count] : undirected) EXPECT_LE(count, 2);
  // Every marker is a corner of some key triangle.
  std::set<int> used;
  for (const auto& t : triangles) used.insert(t.begin(), t.end());
  EXPECT_EQ(used.size(), layout.markers.size());
  // V − E + F = 39 − 100 + 60 = −1: a sphere with three holes.
  EXPECT_EQ(undirected.size(), 100u);
  EXPECT_EQ(static_cast<long>(used.size()) - static_cast<long>(undirected.size()) +
                static_cast<long>(triangles.size()),
            -1);
}

// The key mesh's boundary is the outline of the face (12 edges) and the two eye holes
// (4 edges each); the mouth is spanned. The two eye holes touch at NOSE_BRIDGE, which is
// therefore not a manifold vertex (its triangles form two fans). Steps that need a disk
// or a sphere must treat that pinch.
TEST(MarkerLayout, Ict39KeyMeshBoundaryIsOutlineAndTwoEyesPinchedAtNoseBridge) {
  const MarkerLayout layout = ict39();
  const auto directed = directed_edges(layout.key_triangle_indices());
  std::multimap<int, int> boundary;  // boundary edges: their twin is missing
  for (const auto& [edge, count] : directed) {
    if (directed.find({edge.second, edge.first}) == directed.end()) boundary.emplace(edge.first, edge.second);
  }
  EXPECT_EQ(boundary.size(), 20u);
  std::vector<std::string> pinched;
  for (auto it = boundary.begin(); it != boundary.end(); it = boundary.upper_bound(it->first)) {
    if (boundary.count(it->first) > 1) pinched.push_back(layout.markers[static_cast<std::size_t>(it->first)].name);
  }
  EXPECT_EQ(pinched, (std::vector<std::string>{"NOSE_BRIDGE"}));
  const int eye_r = layout.marker_index("EYE_R_LOW");
  const int eye_l = layout.marker_index("EYE_L_LOW");
  const int chin = layout.marker_index("CHIN_C");
  int boundary_markers_seen = 0;
  for (const int m : {eye_r, eye_l, chin}) boundary_markers_seen += static_cast<int>(boundary.count(m));
  EXPECT_EQ(boundary_markers_seen, 3);
}

// "Counter-clockwise seen from outside the face": each key triangle's normal on the neutral
// head agrees with the head's own (outward, as the OBJ winds it) normals at its corners.
TEST(MarkerLayout, Ict39KeyTrianglesFaceOutwardOnTheNeutralHead) {
  const PolygonMesh head = read_obj(test::ict_kit() / "generic_neutral_mesh.obj");
  const MarkerLayout layout = ict39();
  layout.check(head.vertex_count());
  Vertices normals = Vertices::Zero(head.V.rows(), 3);
  for (std::size_t f = 0; f < head.face_count(); ++f) {
    const auto face = head.face(f);
    Eigen::RowVector3d newell = Eigen::RowVector3d::Zero();  // area-weighted polygon normal
    for (std::size_t k = 0; k < face.size(); ++k) {
      newell += head.V.row(face[k]).cross(head.V.row(face[(k + 1) % face.size()]));
    }
    for (const int v : face) normals.row(v) += newell;
  }
  // The head is wound outward: the nose tip's normal points forward (+Z).
  EXPECT_GT(normals(layout.markers[static_cast<std::size_t>(layout.marker_index("NOSE_TIP"))].vertex, 2), 0.0);
  for (const auto& t : layout.key_triangle_indices()) {
    Eigen::RowVector3d p[3];
    Eigen::RowVector3d corner_normals = Eigen::RowVector3d::Zero();
    for (std::size_t k = 0; k < 3; ++k) {
      const int v = layout.markers[static_cast<std::size_t>(t[k])].vertex;
      p[k] = head.V.row(v);
      corner_normals += normals.row(v).normalized();
    }
    const Eigen::RowVector3d n = (p[1] - p[0]).cross(p[2] - p[0]);
    EXPECT_GT(n.dot(corner_normals), 0.0)
        << layout.markers[static_cast<std::size_t>(t[0])].name << " "
        << layout.markers[static_cast<std::size_t>(t[1])].name << " "
        << layout.markers[static_cast<std::size_t>(t[2])].name;
  }
}

}  // namespace
}  // namespace facerelay
