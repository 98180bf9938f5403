#include <gtest/gtest.h>

#include <Eigen/LU>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "clients/render/png_image.h"
#include "clients/render/rasterizer.h"
#include "core/errors.h"
#include "core/obj.h"
#include "test_data.h"
#include "test_files.h"

namespace facerelay::render {
namespace {

namespace fs = std::filesystem;

const Rgb kWhite{255, 255, 255};

ScreenVertex corner(double x, double y, double depth, Eigen::Vector3d colour) {
  return {Eigen::Vector3d(x, y, depth), colour};
}

using test::read_bytes;
using test::TempFile;
using test::write_bytes;

TEST(Rasterizer, SingleTriangleCoversExactlyThePixelCentresInside) {
  // Legs along x = 10 and y = 10, hypotenuse x + y = 60: a centre (i + .5, j + .5) is inside
  // for i, j >= 10 and i + j <= 59, which is 40 + 39 + ... + 1 = 820 pixels.
  Rasterizer r(64, 64, kWhite);
  const Eigen::Vector3d red(1, 0, 0);
  r.draw_triangle(corner(10, 10, 0, red), corner(50, 10, 0, red), corner(10, 50, 0, red));
  EXPECT_EQ(r.covered_pixels(), 820);
  const Image& image = r.image();
  EXPECT_EQ(image.pixel(20, 20), (Rgb{255, 0, 0}));
  EXPECT_EQ(image.pixel(10, 10), (Rgb{255, 0, 0}));
  EXPECT_EQ(image.pixel(10, 49), (Rgb{255, 0, 0}));
  EXPECT_EQ(image.pixel(9, 20), kWhite);
  EXPECT_EQ(image.pixel(20, 9), kWhite);
  EXPECT_EQ(image.pixel(30, 30), kWhite);  // 30 + 30 > 59: beyond the hypotenuse
  EXPECT_EQ(image.pixel(0, 0), kWhite);
  EXPECT_EQ(image.pixel(63, 63), kWhite);
}

TEST(Rasterizer, EitherWindingAndClippingAtTheBorder) {
  Rasterizer r(20, 20, kWhite);
  const Eigen::Vector3d blue(0, 0, 1);
  // Clockwise on screen, and reaching far outside the picture: covers it all.
  r.draw_triangle(corner(-100, -100, 0, blue), corner(-100, 300, 0, blue),
                  corner(300, -100, 0, blue));
  EXPECT_EQ(r.covered_pixels(), 400);
  EXPECT_EQ(r.image().pixel(19, 19), (Rgb{0, 0, 255}));
}

TEST(Rasterizer, ZBufferKeepsTheNearerTriangleInEitherOrder) {
  const Eigen::Vector3d red(1, 0, 0);
  const Eigen::Vector3d green(0, 1, 0);
  for (const bool near_first : {true, false}) {
    Rasterizer r(32, 32, kWhite);
    const auto draw_near = [&] {
      r.draw_triangle(corner(0, 0, 2.0, red), corner(32, 0, 2.0, red), corner(0, 32, 2.0, red));
    };
    // The far triangle covers the whole picture, tilted in depth but behind everywhere.
    const auto draw_far = [&] {
      r.draw_triangle(corner(-64, -64, 1.0, green), corner(128, -64, 1.5, green),
                      corner(-64, 128, 0.5, green));
    };
    if (near_first) {
      draw_near();
      draw_far();
    } else {
      draw_far();
      draw_near();
    }
    EXPECT_EQ(r.image().pixel(5, 5), (Rgb{255, 0, 0})) << "near first: " << near_first;
    EXPECT_EQ(r.image().pixel(30, 30), (Rgb{0, 255, 0})) << "near first: " << near_first;
  }
}

TEST(Rasterizer, InterpolatesColourBarycentrically) {
  Rasterizer r(3, 1, kWhite);
  // A big triangle whose colour is red at x = 0 and black at x = 3 along the row.
  r.draw_triangle(corner(0, -10, 0, Eigen::Vector3d(1, 0, 0)),
                  corner(0, 10, 0, Eigen::Vector3d(1, 0, 0)),
                  corner(3, 0, 0, Eigen::Vector3d(0, 0, 0)));
  // Pixel (1, 0)'s centre x = 1.5 lies halfway: half red.
  EXPECT_NEAR(r.image().pixel(1, 0).r, 128, 1);
}

TEST(ViewAxes, RightHandedAndOrientedAsDocumented) {
  for (const View v : {View::Front, View::Left, View::Right, View::ThreeQuarter}) {
    const Eigen::Matrix3d a = view_axes(v);
    EXPECT_TRUE((a * a.transpose()).isApprox(Eigen::Matrix3d::Identity(), 1e-12));
    EXPECT_NEAR(a.determinant(), 1.0, 1e-12);
  }
  EXPECT_TRUE(view_axes(View::Front).row(0).isApprox(Eigen::RowVector3d(1, 0, 0)));
  EXPECT_TRUE(view_axes(View::Left).row(0).isApprox(Eigen::RowVector3d(0, 0, -1)));
  EXPECT_TRUE(view_axes(View::Right).row(0).isApprox(Eigen::RowVector3d(0, 0, 1)));
}

/// A unit square in the z = 0 plane split into two quads: red for x < 0, grey for x > 0.
PolygonMesh two_quads() {
  PolygonMesh m;
  m.V.resize(6, 3);
  m.V << -1, -1, 0, 0, -1, 0, 1, -1, 0, -1, 1, 0, 0, 1, 0, 1, 1, 0;
  m.add_face(std::vector<int>{0, 1, 4, 3});
  m.add_face(std::vector<int>{1, 2, 5, 4});
  return m;
}

TEST(RenderMesh, FrontViewPutsPlusXOnTheRightAndPlusYUp) {
  const PolygonMesh m = two_quads();
  RenderOptions options;
  options.width = 40;
  options.height = 40;
  options.ambient = 1.0;  // flat colours, interpolated between the corners
  // Red at x = -1, blue at x = +1: the left of the picture is redder.
  VertexColours by_x(6, 3);
  by_x << 255, 0, 0, 128, 0, 128, 0, 0, 255, 255, 0, 0, 128, 0, 128, 0, 0, 255;
  const Image image_x = render_mesh(m, options, by_x);
  EXPECT_GT(image_x.pixel(4, 20).r, 220);
  EXPECT_GT(image_x.pixel(35, 20).b, 220);
  EXPECT_EQ(image_x.pixel(20, 0), kWhite);  // the 5% margin
  EXPECT_EQ(image_x.pixel(20, 39), kWhite);
  // Green at y = +1, black at y = -1: the top of the picture is green.
  VertexColours by_y(6, 3);
  by_y << 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 255, 0, 0, 255, 0, 0, 255, 0;
  const Image image_y = render_mesh(m, options, by_y);
  EXPECT_GT(image_y.pixel(20, 3).g, 220);
  EXPECT_LT(image_y.pixel(20, 36).g, 35);
}

TEST(RenderMesh, OnlyVerticesDropsFacesWithCornersOutsideTheRange) {
  const PolygonMesh m = two_quads();
  RenderOptions options;
  options.width = 40;
  options.height = 40;
  options.vertex_range = std::array<int, 2>{0, 4};  // the right quad uses vertices 2 and 5
  EXPECT_EQ(drawn_faces(m, options), std::vector<int>{0});
  options.crop = ViewRect{-1.0, -1.0, 1.0, 1.0};
  const Image image = render_mesh(m, options);
  EXPECT_NE(image.pixel(5, 20), kWhite);
  EXPECT_EQ(image.pixel(35, 20), kWhite);
  options.vertex_range = std::array<int, 2>{100, 200};
  EXPECT_THROW(render_mesh(m, options), InvalidInputError);
}

TEST(RenderMesh, IctNeutralFrontViewIsFilledAndSymmetric) {
  const PolygonMesh m = read_obj(test::ict_kit() / "generic_neutral_mesh.obj");
  RenderOptions options;
  options.width = 200;
  options.height = 200;
  options.vertex_range = std::array<int, 2>{0, 11247};  // face and head skin
  const Image image = render_mesh(m, options);
  int covered = 0;
  int mirrored = 0;
  for (int y = 0; y < image.height; ++y) {
    for (int x = 0; x < image.width; ++x) {
      const bool here = image.pixel(x, y) != options.background;
      const bool there = image.pixel(image.width - 1 - x, y) != options.background;
      covered += here;
      mirrored += here && there;
    }
  }
  EXPECT_GT(covered, 200 * 200 / 4);
  EXPECT_GT(mirrored, 0.97 * covered);  // the head is nearly left-right symmetric
  // The centre of the face (around the nose) is drawn.
  EXPECT_NE(image.pixel(100, 100), options.background);
}

TEST(SideBySide, PlacesTheSecondToTheRight) {
  const Image a(2, 3, Rgb{1, 2, 3});
  const Image b(4, 3, Rgb{4, 5, 6});
  const Image both = side_by_side(a, b);
  EXPECT_EQ(both.width, 6);
  EXPECT_EQ(both.height, 3);
  EXPECT_EQ(both.pixel(1, 2), (Rgb{1, 2, 3}));
  EXPECT_EQ(both.pixel(2, 0), (Rgb{4, 5, 6}));
  EXPECT_THROW(side_by_side(a, Image(1, 1, Rgb{})), InvalidInputError);
}

TEST(Png, WrittenPictureReadsBackWithItsSizeAndPixels) {
  Image image(37, 21, Rgb{10, 20, 30});
  image.set_pixel(36, 20, Rgb{200, 100, 50});
  TempFile file("size.png");
  write_png(file.path(), image);
  const Image back = read_png(file.path());
  EXPECT_EQ(back.width, 37);
  EXPECT_EQ(back.height, 21);
  EXPECT_EQ(back.rgb, image.rgb);
}

TEST(Png, ErrorsNameTheFile) {
  TempFile file("not_a.png");
  write_bytes(file.path(), "this is not a png");
  try {
    read_png(file.path());
    FAIL() << "read_png accepted text";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("not_a.png"), std::string::npos) << e.what();
  }
  EXPECT_THROW(write_png(file.path(), Image()), InvalidInputError);
  EXPECT_THROW(write_png(fs::path("/nonexistent-dir/x.png"), Image(1, 1, Rgb{})), IoError);
}

}  // namespace
}  // namespace facerelay::render
