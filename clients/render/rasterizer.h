#pragma once
// A small offline rasterizer for looking at meshes: a z-buffered triangle filler and a
// mesh renderer with an orthographic camera, Lambert shading and per-vertex colours.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "core/mesh.h"
#include "core/ply.h"

namespace facerelay::render {

/// An 8-bit RGB colour.
struct Rgb {
  std::uint8_t r = 0;
  std::uint8_t g = 0;
  std::uint8_t b = 0;
  friend bool operator==(const Rgb&, const Rgb&) = default;
};

/// An RGB picture, rows from the top, three bytes per pixel.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;  ///< width * height * 3 bytes, row after row

  /// A width by height picture filled with `fill`.
  Image(int width, int height, Rgb fill);
  Image() = default;

  /// The colour of pixel (x, y), x to the right and y down from the top-left corner.
  /// \pre 0 <= x < width, 0 <= y < height
  Rgb pixel(int x, int y) const;
  void set_pixel(int x, int y, Rgb colour);
};

/// A triangle corner in screen space: x to the right and y down in pixels (pixel (i, j)
/// covers [i, i + 1) by [j, j + 1), its centre is (i + 0.5, j + 0.5)); depth grows toward
/// the viewer; the colour is linear in [0, 1] per channel.
struct ScreenVertex {
  Eigen::Vector3d position;  ///< (x, y, depth)
  Eigen::Vector3d colour;    ///< (r, g, b) in [0, 1]
};

/// Fills triangles into a picture with a z-buffer: a pixel whose centre lies inside a
/// triangle (edges included, either winding) takes the triangle's colour, interpolated
/// barycentrically, when the interpolated depth is nearer (greater) than what the pixel
/// already holds. Degenerate triangles (zero area) draw nothing.
class Rasterizer {
 public:
  /// A width by height picture of `background` with every depth at -infinity.
  /// \throw InvalidInputError when width or height is not positive.
  Rasterizer(int width, int height, Rgb background);

  /// Draws one triangle; the parts outside the picture are clipped.
  void draw_triangle(const ScreenVertex& a, const ScreenVertex& b, const ScreenVertex& c);

  /// Number of pixels some triangle has covered so far.
  int covered_pixels() const;

  const Image& image() const { return image_; }

 private:
  Image image_;
  std::vector<double> depth_;  ///< width * height, -infinity where nothing was drawn
};

/// Where the orthographic camera stands. The model is +Y up and +Z forward (the ICT head).
enum class View {
  Front,         ///< on +Z looking along -Z: image right is +X
  Left,          ///< on +X looking along -X (the subject's left cheek): image right is -Z
  Right,         ///< on -X looking along +X: image right is +Z
  ThreeQuarter,  ///< on (+X, +Z) / sqrt(2), halfway between Front and Left
};

/// The camera of a View as three orthonormal rows: image right, image up, and toward the
/// viewer (right x up = toward). A model point p is seen at (right . p, up . p) with depth
/// toward . p.
Eigen::Matrix3d view_axes(View view);

/// A rectangle in the camera's (right, up) coordinates, in model units.
struct ViewRect {
  double x0 = 0.0;
  double y0 = 0.0;
  double x1 = 0.0;
  double y1 = 0.0;
};

/// How render_mesh draws a mesh.
struct RenderOptions {
  int width = 800;          ///< picture width in pixels (`--size WxH`)
  int height = 800;         ///< picture height in pixels
  View view = View::Front;  ///< camera (`--view`)
  /// The part of the view plane to show (`--crop x0,y0,x1,y1`); when empty, the bounds of
  /// the drawn vertices with a 5% margin. Either way it is fitted into the picture with one
  /// scale for both axes and centred.
  std::optional<ViewRect> crop;
  /// Draw only faces whose corners all lie in [first, last] (`--only-vertices A-B`).
  std::optional<std::array<int, 2>> vertex_range;
  Rgb background{255, 255, 255};               ///< white
  Eigen::Vector3d base_colour{0.8, 0.8, 0.8};  ///< surface colour without vertex colours
  double ambient = 0.25;                       ///< light reaching every surface, in [0, 1]
};

/// The faces render_mesh draws: all of `mesh`'s faces, or those inside the vertex range.
std::vector<int> drawn_faces(const PolygonMesh& mesh, const RenderOptions& options);

/// The rectangle render_mesh shows for `mesh` when `options.crop` is empty: the view-plane
/// bounds of the corners of the drawn faces, grown by 5% of the larger side on each side.
/// \throw InvalidInputError when no face is drawn.
ViewRect framing(const PolygonMesh& mesh, const RenderOptions& options);

/// Renders `mesh` through an orthographic camera with a z-buffer. Polygons are
/// fan-triangulated from their first corner; nothing is culled (the mesh need not be
/// closed). Shading is Lambert with a headlight, two-sided, per vertex and interpolated:
/// colour = base * (ambient + (1 - ambient) |n . toward|), with n the area-weighted
/// normal of the drawn faces around the vertex and base the vertex's colour when
/// `colours` has one row per vertex, else `options.base_colour`.
/// \throw InvalidInputError when the size is not positive, `colours` is non-empty with
///        a row count other than #V, a face index is out of range, no face is drawn, or
///        the crop rectangle is empty.
Image render_mesh(const PolygonMesh& mesh, const RenderOptions& options,
                  const VertexColours& colours = VertexColours());

/// `left` and `right` next to each other in one picture (left's width plus right's).
/// \throw InvalidInputError when the heights differ.
Image side_by_side(const Image& left, const Image& right);

}  // namespace facerelay::render
