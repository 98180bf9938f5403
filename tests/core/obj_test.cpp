#include "core/obj.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "core/errors.h"
#include "test_data.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

/// A scratch directory for one test binary, removed at exit.
class ObjFiles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("facerelay_obj_test_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  static fs::path write(const std::string& name, const std::string& text) {
    const fs::path path = dir_ / name;
    std::ofstream(path, std::ios::binary) << text;
    return path;
  }

  /// Expects `body` to throw E with a message containing every one of `parts`.
  template <class E, class F>
  static void expect_throw(F body, const std::vector<std::string>& parts) {
    try {
      body();
      ADD_FAILURE() << "no exception";
    } catch (const E& e) {
      for (const auto& part : parts) {
        EXPECT_NE(std::string(e.what()).find(part), std::string::npos)
            << "'" << e.what() << "' lacks '" << part << "'";
      }
    }
  }

  static inline fs::path dir_;
};

std::vector<int> face_vector(const PolygonMesh& m, std::size_t f) {
  const auto face = m.face(f);
  return {face.begin(), face.end()};
}

TEST_F(ObjFiles, MixedPolygonsInTwoPartsKeepOrderAndWinding) {
  // A triangle, a quad and a pentagon in part one; a lone triangle in part two given with
  // negative (relative) indices and v/vt/vn triples.
  const auto path = write("mixed.obj",
                          "# test\n"
                          "mtllib missing.mtl\n"
                          "o first\n"
                          "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv -1 0.5 0\nv 2 0.5 0\n"
                          "vt 0 0\nvn 0 0 1\n"
                          "usemtl skin\n"
                          "f 1 2 3\n"
                          "f 2 6 3 4\n"
                          "g other\n"
                          "f 1 3 4 5 2\n"
                          "o second\n"
                          "v 5 5 5\n  v\t6 5 5\r\nv +7 5 5 1.0\n"
                          "f -3/1/1 -2/1/1 -1/1/1\n");
  const PolygonMesh m = read_obj(path);
  ASSERT_EQ(m.vertex_count(), 9u);
  EXPECT_EQ(m.V(1, 0), 1.0);
  EXPECT_EQ(m.V(4, 0), -1.0);
  EXPECT_EQ(m.V(4, 1), 0.5);
  EXPECT_EQ(m.V(7, 0), 6.0);
  EXPECT_EQ(m.V(8, 0), 7.0);
  ASSERT_EQ(m.face_count(), 4u);
  EXPECT_EQ(face_vector(m, 0), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(face_vector(m, 1), (std::vector<int>{1, 5, 2, 3}));
  EXPECT_EQ(face_vector(m, 2), (std::vector<int>{0, 2, 3, 4, 1}));
  EXPECT_EQ(face_vector(m, 3), (std::vector<int>{6, 7, 8}));
  EXPECT_EQ(m.offsets.back(), static_cast<int>(m.corners.size()));
}

TEST_F(ObjFiles, VertexOnlyFileHasNoFaces) {
  const auto path = write("points.obj", "v 1 2 3\nv 4 5 6\n");
  const PolygonMesh m = read_obj(path);
  EXPECT_EQ(m.vertex_count(), 2u);
  EXPECT_EQ(m.face_count(), 0u);
  const Vertices V = read_obj_vertices(path);
  EXPECT_EQ(V, m.V);
}

TEST_F(ObjFiles, ReadsCorrectlyRoundedDecimals) {
  const auto path = write("decimals.obj", "v 0.00000 -2.48251 11.83870\nv 0.1 0.2 0.3\n");
  const Vertices V = read_obj_vertices(path);
  EXPECT_EQ(V(0, 1), -2.48251);
  EXPECT_EQ(V(0, 2), 11.83870);
  EXPECT_EQ(V(1, 0), 0.1);
  EXPECT_EQ(V(1, 1), 0.2);
  EXPECT_EQ(V(1, 2), 0.3);
  EXPECT_EQ(read_obj(path).V, V);
}

TEST_F(ObjFiles, MissingFileIsIoErrorNamingPath) {
  const fs::path path = dir_ / "does_not_exist.obj";
  expect_throw<IoError>([&] { read_obj(path); }, {"read_obj", "does_not_exist.obj"});
  expect_throw<IoError>([&] { read_obj_vertices(path); },
                        {"read_obj_vertices", "does_not_exist.obj"});
}

TEST_F(ObjFiles, OutOfRangeIndexIsRejectedWithLine) {
  const auto path = write("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n");
  expect_throw<InvalidInputError>([&] { read_obj(path); },
                                  {"range.obj", "line 5", "index 4"});
}

TEST_F(ObjFiles, NegativeIndexBeforeStartIsRejected) {
  const auto path = write("negative.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n");
  expect_throw<InvalidInputError>([&] { read_obj(path); }, {"negative.obj", "line 4"});
}

TEST_F(ObjFiles, ZeroIndexIsRejected) {
  const auto path = write("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
  expect_throw<InvalidInputError>([&] { read_obj(path); }, {"zero.obj", "line 4"});
}

TEST_F(ObjFiles, FaceWithTwoCornersIsRejectedWithLine) {
  const auto path = write("degenerate.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2\n");
  expect_throw<InvalidInputError>([&] { read_obj(path); },
                                  {"degenerate.obj", "line 5", "2 corners"});
}

TEST_F(ObjFiles, LargeNgonsReadUpTo255Corners) {
  // tinyobjloader keeps a face's corner count in an unsigned char.
  for (const int n : {255, 300}) {
    std::string text;
    for (int i = 0; i < n; ++i) text += "v " + std::to_string(i) + " " + std::to_string(i % 7) + " 0\n";
    text += "f";
    for (int i = 1; i <= n; ++i) text += " " + std::to_string(i);
    text += "\nf 1 2 3\n";
    const auto path = write("ngon" + std::to_string(n) + ".obj", text);
    if (n <= 255) {
      const PolygonMesh m = read_obj(path);
      ASSERT_EQ(m.face_count(), 2u);
      EXPECT_EQ(m.face(0).size(), static_cast<std::size_t>(n));
      EXPECT_EQ(m.face(0).back(), n - 1);
      EXPECT_EQ(face_vector(m, 1), (std::vector<int>{0, 1, 2}));
    } else {
      expect_throw<InvalidInputError>([&] { read_obj(path); }, {"more than 255 corners"});
    }
  }
}

TEST_F(ObjFiles, FileWithoutVerticesIsRejected) {
  const auto path = write("empty.obj", "# nothing here\nvt 0 0\n");
  expect_throw<InvalidInputError>([&] { read_obj(path); }, {"empty.obj", "no vertices"});
  expect_throw<InvalidInputError>([&] { read_obj_vertices(path); },
                                  {"empty.obj", "no vertices"});
}

TEST_F(ObjFiles, ShortVertexLineIsRejectedWithLine) {
  const auto path = write("short.obj", "v 0 0 0\nv 1 0\n");
  expect_throw<InvalidInputError>([&] { read_obj_vertices(path); }, {"short.obj", "line 2"});
}

TEST_F(ObjFiles, WriteReadRoundTripIsExact) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  PolygonMesh m;
  m.V.resize(300, 3);
  for (Eigen::Index i = 0; i < m.V.rows(); ++i) {
    for (int k = 0; k < 3; ++k) m.V(i, k) = uniform(rng) * std::pow(10.0, (i % 13) - 6);
  }
  m.V(0, 0) = std::numeric_limits<double>::denorm_min();
  m.V(0, 1) = -0.0;
  m.V(0, 2) = 1e300;
  std::uniform_int_distribution<int> vertex(0, 299);
  for (int f = 0; f < 100; ++f) {
    std::vector<int> face(3 + f % 5);  // triangles to heptagons
    for (int& v : face) v = vertex(rng);
    m.add_face(face);
  }
  const fs::path path = dir_ / "round_trip.obj";
  write_obj(path, m);
  const PolygonMesh back = read_obj(path);
  ASSERT_EQ(back.vertex_count(), m.vertex_count());
  for (Eigen::Index i = 0; i < m.V.rows(); ++i) {
    for (int k = 0; k < 3; ++k) {
      ASSERT_EQ(back.V(i, k), m.V(i, k)) << "vertex " << i << " coordinate " << k;
    }
  }
  EXPECT_TRUE(std::signbit(back.V(0, 1)));
  EXPECT_EQ(back.corners, m.corners);
  EXPECT_EQ(back.offsets, m.offsets);
  EXPECT_EQ(read_obj_vertices(path), m.V);
}

TEST_F(ObjFiles, WriteToMissingFolderIsIoError) {
  PolygonMesh m;
  m.V = Vertices::Zero(3, 3);
  expect_throw<IoError>([&] { write_obj(dir_ / "no" / "such" / "dir.obj", m); },
                        {"write_obj", "dir.obj"});
}

/// The ICT face kit, neutral loaded once.
class IctKit : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    neutral_ = new PolygonMesh(read_obj(test::ict_kit() / "generic_neutral_mesh.obj"));
  }
  static void TearDownTestSuite() {
    delete neutral_;
    neutral_ = nullptr;
  }
  static inline PolygonMesh* neutral_ = nullptr;
};

// The data README says 26,384 quads; the file holds 25,836 quads and 548 triangles (all
// of them in the gums, teeth and eyeballs, vertex 14062 on). The face part is all quads.
TEST_F(IctKit, NeutralHas26719VerticesAnd26384Faces) {
  EXPECT_EQ(neutral_->vertex_count(), 26719u);
  ASSERT_EQ(neutral_->face_count(), 26384u);
  std::size_t quads = 0;
  std::size_t triangles = 0;
  for (std::size_t f = 0; f < neutral_->face_count(); ++f) {
    const auto face = neutral_->face(f);
    if (face.size() == 4) ++quads;
    if (face.size() == 3) {
      ++triangles;
      EXPECT_GE(*std::min_element(face.begin(), face.end()), 14062) << "face " << f;
    }
  }
  EXPECT_EQ(quads, 25836u);
  EXPECT_EQ(triangles, 548u);
  // The file's first face is `f 874/1 12/2 871/3 873/4`.
  EXPECT_EQ(face_vector(*neutral_, 0), (std::vector<int>{873, 11, 870, 872}));
  // Every vertex is used by some face.
  std::vector<bool> used(neutral_->vertex_count(), false);
  for (const int v : neutral_->corners) used[static_cast<std::size_t>(v)] = true;
  EXPECT_EQ(std::count(used.begin(), used.end(), false), 0);
}

TEST_F(IctKit, FastVertexReaderAgreesWithFullReader) {
  const Vertices V = read_obj_vertices(test::ict_kit() / "generic_neutral_mesh.obj");
  EXPECT_EQ(V, neutral_->V);
}

TEST_F(IctKit, IdentitiesShareTheNeutralTopology) {
  for (const char* name : {"actor", "target_a", "target_b"}) {
    const PolygonMesh identity = read_obj(test::ict_kit() / "identities" / (std::string(name) + ".obj"));
    EXPECT_EQ(identity.vertex_count(), 26719u) << name;
    EXPECT_EQ(identity.corners, neutral_->corners) << name;
    EXPECT_EQ(identity.offsets, neutral_->offsets) << name;
    EXPECT_NE(identity.V, neutral_->V) << name;
  }
}

TEST_F(IctKit, ExpressionsAreVertexOnlyWithTheNeutralVertexCount) {
  std::vector<fs::path> paths;
  for (const auto& entry : fs::directory_iterator(test::ict_kit() / "expressions")) {
    if (entry.path().extension() == ".obj") paths.push_back(entry.path());
  }
  std::sort(paths.begin(), paths.end());
  ASSERT_EQ(paths.size(), 53u);

  const auto start = std::chrono::steady_clock::now();
  std::vector<Vertices> shapes;
  shapes.reserve(paths.size());
  for (const auto& path : paths) shapes.push_back(read_obj_vertices(path));
  const auto stop = std::chrono::steady_clock::now();
  // Reported, not asserted (no timed assertions).
  std::printf("[ timing   ] read_obj_vertices of %zu expressions: %.1f ms\n", paths.size(),
              std::chrono::duration<double, std::milli>(stop - start).count());

  std::size_t moving = 0;
  for (std::size_t e = 0; e < shapes.size(); ++e) {
    ASSERT_EQ(shapes[e].rows(), 26719) << paths[e];
    const double max_delta = (shapes[e] - neutral_->V).cwiseAbs().maxCoeff();
    EXPECT_LT(max_delta, 10.0) << paths[e];  // cm: an expression moves the face, not the head
    if (max_delta > 0.0) ++moving;
  }
  EXPECT_EQ(moving, shapes.size());
  // The full reader sees no faces in an expression.
  EXPECT_EQ(read_obj(paths.front()).face_count(), 0u);
}

}  // namespace
}  // namespace facerelay
