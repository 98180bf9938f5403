#include "core/ply.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/errors.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

class PlyFiles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("facerelay_ply_test_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  static inline fs::path dir_;
};

/// A square pyramid over a unit quad: one quad and four triangles, positions exact in float.
PolygonMesh pyramid() {
  PolygonMesh m;
  m.V.resize(5, 3);
  m.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0.5, 0.5, 0.75;
  m.add_face(std::vector<int>{0, 3, 2, 1});
  m.add_face(std::vector<int>{0, 1, 4});
  m.add_face(std::vector<int>{1, 2, 4});
  m.add_face(std::vector<int>{2, 3, 4});
  m.add_face(std::vector<int>{3, 0, 4});
  return m;
}

TEST_F(PlyFiles, BinaryRoundTripWithoutColours) {
  const PolygonMesh m = pyramid();
  const fs::path path = dir_ / "plain.ply";
  write_ply(path, m);
  VertexColours colours(2, 3);
  const PolygonMesh back = read_ply(path, &colours);
  EXPECT_EQ(back.V, m.V);
  EXPECT_EQ(back.corners, m.corners);
  EXPECT_EQ(back.offsets, m.offsets);
  EXPECT_EQ(colours.rows(), 0);
  // Header, 5 × 12 position bytes, 5 count bytes, 16 index ints.
  const std::string header =
      "ply\nformat binary_little_endian 1.0\ncomment facerelay write_ply\n"
      "element vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 5\nproperty list uchar int vertex_indices\nend_header\n";
  EXPECT_EQ(fs::file_size(path), header.size() + 5 * 12 + 5 + 16 * 4);
  std::ifstream in(path, std::ios::binary);
  std::string start(header.size(), '\0');
  in.read(start.data(), static_cast<std::streamsize>(start.size()));
  EXPECT_EQ(start, header);
}

TEST_F(PlyFiles, PositionsAreRoundedToFloat) {
  PolygonMesh m = pyramid();
  m.V(4, 0) = 0.1;
  const fs::path path = dir_ / "float.ply";
  write_ply(path, m);
  EXPECT_EQ(read_ply(path).V(4, 0), static_cast<double>(0.1f));
}

TEST_F(PlyFiles, ColoursRoundTrip) {
  const PolygonMesh m = pyramid();
  VertexColours colours(5, 3);
  colours << 0, 0, 0, 255, 0, 0, 0, 255, 0, 0, 0, 255, 12, 200, 255;
  const fs::path path = dir_ / "colour.ply";
  write_ply(path, m, colours);
  VertexColours back_colours;
  const PolygonMesh back = read_ply(path, &back_colours);
  EXPECT_EQ(back.V, m.V);
  EXPECT_EQ(back.corners, m.corners);
  EXPECT_EQ(back_colours, colours);
}

TEST_F(PlyFiles, WrongColourRowCountIsRejected) {
  const VertexColours colours = VertexColours::Zero(4, 3);
  try {
    write_ply(dir_ / "bad_colour.ply", pyramid(), colours);
    FAIL() << "no exception";
  } catch (const InvalidInputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("write_ply"), std::string::npos) << message;
    EXPECT_NE(message.find("4 colour rows for 5 vertices"), std::string::npos) << message;
  }
}

TEST_F(PlyFiles, VertexOnlyMeshRoundTrips) {
  PolygonMesh m;
  m.V.resize(2, 3);
  m.V << 1, 2, 3, -4, -5, -6;
  const fs::path path = dir_ / "points.ply";
  write_ply(path, m);
  const PolygonMesh back = read_ply(path);
  EXPECT_EQ(back.V, m.V);
  EXPECT_EQ(back.face_count(), 0u);
}

TEST_F(PlyFiles, ReadsAsciiWithExtraProperties) {
  const fs::path path = dir_ / "ascii.ply";
  std::ofstream(path) << "ply\nformat ascii 1.0\ncomment hand-written\n"
                         "element vertex 4\nproperty double x\nproperty double y\n"
                         "property double z\nproperty float confidence\n"
                         "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                         "element face 2\nproperty uchar flags\n"
                         "property list uchar int vertex_indices\n"
                         "element edge 1\nproperty int vertex1\nproperty int vertex2\n"
                         "end_header\n"
                         "0 0 0 0.5 10 20 30\n1 0 0 0.5 40 50 60\n1 1 0.25 0.5 70 80 90\n"
                         "0 1 0 0.5 1 2 3\n"
                         "7 3 0 1 2\n7 4 0 1 2 3\n0 1\n";
  VertexColours colours;
  const PolygonMesh m = read_ply(path, &colours);
  ASSERT_EQ(m.vertex_count(), 4u);
  EXPECT_EQ(m.V(2, 2), 0.25);
  ASSERT_EQ(m.face_count(), 2u);
  EXPECT_EQ(m.face(1).size(), 4u);
  EXPECT_EQ(m.corners, (std::vector<int>{0, 1, 2, 0, 1, 2, 3}));
  ASSERT_EQ(colours.rows(), 4);
  EXPECT_EQ(colours(2, 1), 80);
  EXPECT_EQ(colours(3, 2), 3);
}

TEST_F(PlyFiles, MalformedFilesAreRejected) {
  const fs::path range = dir_ / "range.ply";
  std::ofstream(range) << "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                          "property float y\nproperty float z\nelement face 1\n"
                          "property list uchar int vertex_indices\nend_header\n"
                          "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n";
  EXPECT_THROW(read_ply(range), InvalidInputError);

  const fs::path truncated = dir_ / "truncated.ply";
  write_ply(truncated, pyramid());
  fs::resize_file(truncated, fs::file_size(truncated) - 3);
  EXPECT_THROW(read_ply(truncated), InvalidInputError);

  const fs::path big_endian = dir_ / "big.ply";
  std::ofstream(big_endian) << "ply\nformat binary_big_endian 1.0\nelement vertex 0\n"
                               "property float x\nend_header\n";
  EXPECT_THROW(read_ply(big_endian), InvalidInputError);

  EXPECT_THROW(read_ply(dir_ / "missing.ply"), IoError);
}

double luminance(const Eigen::Matrix<std::uint8_t, 1, 3>& rgb) {
  return 0.2126 * rgb(0) + 0.7152 * rgb(1) + 0.0722 * rgb(2);
}

TEST(ColourRamp, EndpointsAreViridisAndClamped) {
  using Rgb = Eigen::Matrix<std::uint8_t, 1, 3>;
  EXPECT_EQ(colour_ramp(0.0), Rgb(68, 1, 84));
  EXPECT_EQ(colour_ramp(1.0), Rgb(253, 231, 37));
  EXPECT_EQ(colour_ramp(0.5), Rgb(33, 145, 140));
  EXPECT_EQ(colour_ramp(-3.0), colour_ramp(0.0));
  EXPECT_EQ(colour_ramp(7.0), colour_ramp(1.0));
  EXPECT_EQ(colour_ramp(5.0, 5.0, 10.0), colour_ramp(0.0));
  EXPECT_EQ(colour_ramp(10.0, 5.0, 10.0), colour_ramp(1.0));
  EXPECT_EQ(colour_ramp(7.5, 5.0, 10.0), colour_ramp(0.5));
  EXPECT_EQ(colour_ramp(std::nan("")), colour_ramp(0.0));
  EXPECT_EQ(colour_ramp(3.0, 1.0, 1.0), colour_ramp(0.0));
}

TEST(ColourRamp, LuminanceRisesMonotonically) {
  double previous = luminance(colour_ramp(0.0));
  for (int i = 1; i <= 200; ++i) {
    const double current = luminance(colour_ramp(i / 200.0));
    EXPECT_GT(current, previous) << "at " << i / 200.0;
    previous = current;
  }
  EXPECT_GT(luminance(colour_ramp(1.0)) - luminance(colour_ramp(0.0)), 150.0);
}

}  // namespace
}  // namespace facerelay
