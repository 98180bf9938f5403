// facerelay-rig's mesh numbering for layouts, end to end: `export --mesh` (a mesh file as
// build reads it, for the viewer's marker editor) and `layout-check`, on the ICT kit's
// generic neutral and ict39; the files read back with core's and mesh_io's readers.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>

#include "core/marker_layout.h"
#include "core/mesh_io/mesh_import.h"
#include "core/obj.h"
#include "core/units.h"
#include "rig_cli_run.h"
#include "test_data.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;
using test::CliRun;
using test::quoted;
using test::slurp;

class RigMeshCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fs::path(::testing::TempDir()) / ("facerelay_rig_mesh_cli_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  static fs::path layout_path() { return test::ict_kit() / "markers/ict39.json"; }

  /// Runs facerelay-rig with `args` (shell words), capturing its output.
  CliRun run(const std::string& args) const { return test::run_cli(FACERELAY_RIG_EXE, args, dir_); }

  fs::path dir_;
};

/// The vertices of `a` and `b` (in cm and m) equal to float precision, in the same order.
void expect_same_vertices_cm_m(const Vertices& cm, const Vertices& m, const std::string& what) {
  ASSERT_EQ(m.rows(), cm.rows()) << what;
  double worst = 0.0;
  for (Eigen::Index v = 0; v < cm.rows(); ++v)
    for (int k = 0; k < 3; ++k) worst = std::max(worst, std::abs(100.0 * m(v, k) - cm(v, k)));
  EXPECT_LT(worst, 1e-5) << what << ": largest difference in cm";
}

/// `path`'s bytes with its `_STREAM_VERTEX` attribute renamed (same length): a GLB of
/// another writer, read welded.
void write_without_stream_attribute(const fs::path& from, const fs::path& to) {
  std::string bytes = slurp(from);
  const std::size_t at = bytes.find("_STREAM_VERTEX");
  ASSERT_NE(at, std::string::npos);
  bytes[at + 13] = 'Y';
  std::ofstream(to, std::ios::binary) << bytes;
}

TEST_F(RigMeshCli, ExportMeshWritesTheNumberingBuildReads) {
  // The marker editor's contract: export --mesh M writes M as build --mesh reads it
  // (read_mesh), so that the GLB's _STREAM_VERTEX numbering is the rig's. The kit's OBJ
  // (core's reader, file order) ...
  const fs::path obj = test::ict_kit() / "generic_neutral_mesh.obj";
  const fs::path glb = dir_ / "neutral_mesh.glb";
  const CliRun exported =
      run("export --mesh " + quoted(obj.string()) + " --gltf " + quoted(glb.string()));
  ASSERT_EQ(exported.status, 0) << exported.err;
  EXPECT_NE(exported.out.find("read by      core OBJ reader"), std::string::npos) << exported.out;
  EXPECT_NE(exported.out.find("26719 (the stream's, in its order)"), std::string::npos)
      << exported.out;
  const mesh_io::MeshRead source = mesh_io::read_mesh(obj);
  const mesh_io::MeshRead back = mesh_io::read_mesh(glb);
  EXPECT_EQ(back.units, Units::Metres);
  EXPECT_EQ(back.welded, source.welded + 1997u) << "the seam copies, joined through the map";
  expect_same_vertices_cm_m(source.mesh.V, back.mesh.V, "OBJ -> GLB");
  ASSERT_TRUE(back.mesh.V.allFinite());

  // --mesh-units names the OBJ's unit: the same vertices, the GLB's metres scaled by it.
  const fs::path glb_mm = dir_ / "neutral_mesh_mm.glb";
  const CliRun named = run("export --mesh " + quoted(obj.string()) + " --mesh-units mm --gltf " +
                           quoted(glb_mm.string()));
  ASSERT_EQ(named.status, 0) << named.err;
  EXPECT_NE(named.out.find("mm (--mesh-units) -> m (x 0.001)"), std::string::npos) << named.out;
  const mesh_io::MeshRead back_mm = mesh_io::read_mesh(glb_mm);
  ASSERT_EQ(back_mm.mesh.vertex_count(), back.mesh.vertex_count());
  EXPECT_LT((10.0 * back_mm.mesh.V - back.mesh.V).cwiseAbs().maxCoeff(), 1e-7) << "metres";

  // ... and a GLB of another writer, welded at equal positions (or not, --mesh-weld none):
  // the export holds the welded numbering, which its _STREAM_VERTEX then keeps.
  const fs::path foreign = dir_ / "foreign.glb";
  write_without_stream_attribute(glb, foreign);
  for (const std::string weld : {"position", "none"}) {
    const fs::path again = dir_ / ("foreign_" + weld + ".glb");
    const CliRun r = run("export --mesh " + quoted(foreign.string()) + " --mesh-weld " + weld +
                         " --gltf " + quoted(again.string()));
    ASSERT_EQ(r.status, 0) << r.err;
    mesh_io::MeshReadOptions options;
    options.weld = weld == "none" ? mesh_io::MeshWeld::None : mesh_io::MeshWeld::Position;
    const mesh_io::MeshRead welded = mesh_io::read_mesh(foreign, options);
    const mesh_io::MeshRead reread = mesh_io::read_mesh(again);
    std::cout << "foreign GLB, --mesh-weld " << weld << ": " << welded.mesh.vertex_count()
              << " vertices\n";
    if (weld == "none") {
      EXPECT_EQ(welded.mesh.vertex_count(), 26719u + 1997u);
    } else {
      EXPECT_LT(welded.mesh.vertex_count(), 26719u);
    }
    ASSERT_EQ(reread.mesh.vertex_count(), welded.mesh.vertex_count()) << weld;
    EXPECT_EQ(reread.mesh.V, welded.mesh.V) << weld << ": metres in, metres out";
    EXPECT_EQ(reread.mesh.corners, welded.mesh.corners) << weld;
  }
}

TEST_F(RigMeshCli, LayoutCheckAcceptsWhatBuildAcceptsWithEachMarkersVertex) {
  const fs::path obj = test::ict_kit() / "generic_neutral_mesh.obj";
  const CliRun ok = run("layout-check --layout " + quoted(layout_path().string()) + " --mesh " +
                        quoted(obj.string()));
  ASSERT_EQ(ok.status, 0) << ok.err;
  EXPECT_NE(ok.out.find(": accepted"), std::string::npos) << ok.out;
  EXPECT_NE(ok.out.find("ict39: 39 markers"), std::string::npos) << ok.out;
  // every marker line: the layout's vertex, the OBJ's position, its roles
  const MarkerLayout layout = read_marker_layout(layout_path());
  const Vertices v = read_obj_vertices(obj);
  std::istringstream lines(ok.out);
  std::string line;
  std::size_t seen = 0;
  while (std::getline(lines, line)) {
    std::istringstream words(line);
    std::string word, name, roles;
    int vertex = -1;
    double x = 0, y = 0, z = 0;
    if (!(words >> word) || word != "marker") continue;
    words >> name >> vertex >> x >> y >> z;
    std::getline(words, roles);
    const int i = layout.marker_index(name);
    ASSERT_GE(i, 0) << line;
    EXPECT_EQ(vertex, layout.markers[static_cast<std::size_t>(i)].vertex) << line;
    EXPECT_NEAR(x, v(vertex, 0), 1e-6) << line;
    EXPECT_NEAR(y, v(vertex, 1), 1e-6) << line;
    EXPECT_NEAR(z, v(vertex, 2), 1e-6) << line;
    const std::map<std::string, std::string> expected_roles = {
        {"MOUTH_R", " mouth_corner_right"}, {"FH_C", " rigid"}, {"UL_C", " upper_lip"}};
    if (expected_roles.contains(name)) {
      EXPECT_EQ(roles, expected_roles.at(name)) << line;
    }
    ++seen;
  }
  EXPECT_EQ(seen, layout.markers.size());

  // what build refuses: two markers on one vertex, a vertex past the mesh, a cm layout
  // on a mesh named m
  std::string text = slurp(layout_path());
  const std::string fh_c = "\"vertex\": 1643";
  const std::size_t at = text.find(fh_c);
  ASSERT_NE(at, std::string::npos);
  const fs::path shared = dir_ / "shared_vertex.json";
  std::ofstream(shared) << std::string(text).replace(at, fh_c.size(), "\"vertex\": 348");
  const CliRun twice =
      run("layout-check --layout " + quoted(shared.string()) + " --mesh " + quoted(obj.string()));
  EXPECT_EQ(twice.status, 1);
  EXPECT_NE(twice.err.find("vertex 348 of 'FH_C' already holds marker 'FH_R'"), std::string::npos)
      << twice.err;
  const fs::path past = dir_ / "past_the_mesh.json";
  std::ofstream(past) << std::string(text).replace(at, fh_c.size(), "\"vertex\": 26719");
  const CliRun beyond =
      run("layout-check --layout " + quoted(past.string()) + " --mesh " + quoted(obj.string()));
  EXPECT_EQ(beyond.status, 1);
  EXPECT_NE(beyond.err.find("not below the mesh's 26719 vertices"), std::string::npos)
      << beyond.err;
  const CliRun units = run("layout-check --layout " + quoted(layout_path().string()) + " --mesh " +
                           quoted(obj.string()) + " --mesh-units m");
  EXPECT_EQ(units.status, 1);
  EXPECT_NE(units.err.find("indexes a mesh in cm, the mesh is in m"), std::string::npos)
      << units.err;
}

}  // namespace
}  // namespace facerelay
