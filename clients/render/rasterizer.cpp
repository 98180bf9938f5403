#include "clients/render/rasterizer.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/errors.h"

namespace facerelay::render {

namespace {

std::uint8_t to_byte(double channel) {
  return static_cast<std::uint8_t>(std::lround(std::clamp(channel, 0.0, 1.0) * 255.0));
}

/// Twice the signed area of the triangle (a, b, p) in the screen plane; only its sign
/// relative to the whole triangle's matters.
double edge(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double px, double py) {
  return (b.x() - a.x()) * (py - a.y()) - (b.y() - a.y()) * (px - a.x());
}

}  // namespace

Image::Image(int width_in, int height_in, Rgb fill) : width(width_in), height(height_in) {
  rgb.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 3);
  for (std::size_t i = 0; i < rgb.size(); i += 3) {
    rgb[i] = fill.r;
    rgb[i + 1] = fill.g;
    rgb[i + 2] = fill.b;
  }
}

Rgb Image::pixel(int x, int y) const {
  const std::size_t i = (static_cast<std::size_t>(y) * width + x) * 3;
  return {rgb[i], rgb[i + 1], rgb[i + 2]};
}

void Image::set_pixel(int x, int y, Rgb colour) {
  const std::size_t i = (static_cast<std::size_t>(y) * width + x) * 3;
  rgb[i] = colour.r;
  rgb[i + 1] = colour.g;
  rgb[i + 2] = colour.b;
}

Rasterizer::Rasterizer(int width, int height, Rgb background) {
  if (width <= 0 || height <= 0) {
    throw InvalidInputError("Rasterizer: picture size " + std::to_string(width) + "x" +
                            std::to_string(height) + " is not positive");
  }
  image_ = Image(width, height, background);
  depth_.assign(static_cast<std::size_t>(width) * height, -std::numeric_limits<double>::infinity());
}

void Rasterizer::draw_triangle(const ScreenVertex& a, const ScreenVertex& b,
                               const ScreenVertex& c) {
  const Eigen::Vector3d& pa = a.position;
  const Eigen::Vector3d& pb = b.position;
  const Eigen::Vector3d& pc = c.position;
  const double area = edge(pa, pb, pc.x(), pc.y());
  if (!(std::abs(area) > 0.0)) return;  // degenerate, or NaN coordinates

  const int x_begin = std::max(0, static_cast<int>(std::floor(std::min({pa.x(), pb.x(), pc.x()}))));
  const int y_begin = std::max(0, static_cast<int>(std::floor(std::min({pa.y(), pb.y(), pc.y()}))));
  const int x_end =
      std::min(image_.width, static_cast<int>(std::ceil(std::max({pa.x(), pb.x(), pc.x()}))) + 1);
  const int y_end =
      std::min(image_.height, static_cast<int>(std::ceil(std::max({pa.y(), pb.y(), pc.y()}))) + 1);

  // Barycentric weights from the three edge functions, divided by the signed area so that
  // both windings give weights in [0, 1] inside. Neighbouring triangles evaluate a shared
  // edge with the same arithmetic, so no pixel centre on it is missed by both.
  for (int y = y_begin; y < y_end; ++y) {
    const double py = y + 0.5;
    for (int x = x_begin; x < x_end; ++x) {
      const double px = x + 0.5;
      const double wa = edge(pb, pc, px, py) / area;
      const double wb = edge(pc, pa, px, py) / area;
      const double wc = edge(pa, pb, px, py) / area;
      if (wa < 0.0 || wb < 0.0 || wc < 0.0) continue;
      const double depth = wa * pa.z() + wb * pb.z() + wc * pc.z();
      double& held = depth_[static_cast<std::size_t>(y) * image_.width + x];
      if (!(depth > held)) continue;
      held = depth;
      const Eigen::Vector3d colour = wa * a.colour + wb * b.colour + wc * c.colour;
      image_.set_pixel(x, y, {to_byte(colour.x()), to_byte(colour.y()), to_byte(colour.z())});
    }
  }
}

int Rasterizer::covered_pixels() const {
  return static_cast<int>(std::count_if(depth_.begin(), depth_.end(), [](double d) {
    return d > -std::numeric_limits<double>::infinity();
  }));
}

Eigen::Matrix3d view_axes(View view) {
  Eigen::Vector3d toward = Eigen::Vector3d::UnitZ();  // View::Front
  switch (view) {
    case View::Front:
      break;
    case View::Left:
      toward = Eigen::Vector3d::UnitX();
      break;
    case View::Right:
      toward = -Eigen::Vector3d::UnitX();
      break;
    case View::ThreeQuarter:
      toward = Eigen::Vector3d(1.0, 0.0, 1.0).normalized();
      break;
  }
  const Eigen::Vector3d up = Eigen::Vector3d::UnitY();
  Eigen::Matrix3d axes;
  axes.row(0) = up.cross(toward);  // right, so that right x up = toward
  axes.row(1) = up;
  axes.row(2) = toward;
  return axes;
}

std::vector<int> drawn_faces(const PolygonMesh& mesh, const RenderOptions& options) {
  std::vector<int> faces;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    if (options.vertex_range) {
      // Not a structured binding: clang before 16 cannot capture one in a lambda.
      const int first = (*options.vertex_range)[0];
      const int last = (*options.vertex_range)[1];
      const auto corners = mesh.face(f);
      const bool inside = std::all_of(corners.begin(), corners.end(),
                                      [&](int v) { return v >= first && v <= last; });
      if (!inside) continue;
    }
    faces.push_back(static_cast<int>(f));
  }
  return faces;
}

ViewRect framing(const PolygonMesh& mesh, const RenderOptions& options) {
  const Eigen::Matrix3d axes = view_axes(options.view);
  const auto n = static_cast<int>(mesh.vertex_count());
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  for (const int f : drawn_faces(mesh, options)) {
    for (const int v : mesh.face(f)) {
      if (v < 0 || v >= n) {
        throw InvalidInputError("framing: face " + std::to_string(f) + " has corner " +
                                std::to_string(v) + " outside the " + std::to_string(n) +
                                " vertices");
      }
      const Eigen::Vector3d p = mesh.V.row(v).transpose();
      const Eigen::Vector2d q(axes.row(0).dot(p), axes.row(1).dot(p));
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
  }
  if (!(lo.x() <= hi.x())) {
    throw InvalidInputError("framing: no face to draw (" + std::to_string(mesh.face_count()) +
                            " faces, none inside the vertex range)");
  }
  const double margin = 0.05 * std::max({hi.x() - lo.x(), hi.y() - lo.y(), 1e-9});
  return {lo.x() - margin, lo.y() - margin, hi.x() + margin, hi.y() + margin};
}

Image render_mesh(const PolygonMesh& mesh, const RenderOptions& options,
                  const VertexColours& colours) {
  const auto n = static_cast<int>(mesh.vertex_count());
  if (colours.rows() != 0 && colours.rows() != n) {
    throw InvalidInputError("render_mesh: " + std::to_string(colours.rows()) +
                            " vertex colours for " + std::to_string(n) + " vertices");
  }
  Rasterizer rasterizer(options.width, options.height, options.background);
  const ViewRect rect = options.crop ? *options.crop : framing(mesh, options);
  if (!(rect.x1 > rect.x0) || !(rect.y1 > rect.y0)) {
    throw InvalidInputError("render_mesh: empty view rectangle " + std::to_string(rect.x0) + "," +
                            std::to_string(rect.y0) + "," + std::to_string(rect.x1) + "," +
                            std::to_string(rect.y1));
  }
  const std::vector<int> faces = drawn_faces(mesh, options);
  if (faces.empty()) throw InvalidInputError("render_mesh: no face to draw");

  // Area-weighted vertex normals over the drawn faces (fan triangles' cross products).
  Vertices normals = Vertices::Zero(n, 3);
  for (const int f : faces) {
    const auto corners = mesh.face(f);
    for (const int v : corners) {
      if (v < 0 || v >= n) {
        throw InvalidInputError("render_mesh: face " + std::to_string(f) + " has corner " +
                                std::to_string(v) + " outside the " + std::to_string(n) +
                                " vertices");
      }
    }
    const Eigen::Vector3d p0 = mesh.V.row(corners[0]).transpose();
    Eigen::Vector3d face_normal = Eigen::Vector3d::Zero();
    for (std::size_t k = 1; k + 1 < corners.size(); ++k) {
      const Eigen::Vector3d p1 = mesh.V.row(corners[k]).transpose();
      const Eigen::Vector3d p2 = mesh.V.row(corners[k + 1]).transpose();
      face_normal += (p1 - p0).cross(p2 - p0);
    }
    for (const int v : corners) normals.row(v) += face_normal.transpose();
  }

  // One scale for both axes, the rectangle centred in the picture; image y grows down.
  const double scale =
      std::min(options.width / (rect.x1 - rect.x0), options.height / (rect.y1 - rect.y0));
  const double centre_x = 0.5 * (rect.x0 + rect.x1);
  const double centre_y = 0.5 * (rect.y0 + rect.y1);
  const Eigen::Matrix3d axes = view_axes(options.view);
  const Eigen::Vector3d toward = axes.row(2).transpose();
  const double ambient = std::clamp(options.ambient, 0.0, 1.0);

  std::vector<ScreenVertex> screen(static_cast<std::size_t>(n));
  std::vector<bool> is_projected(static_cast<std::size_t>(n), false);
  const auto project = [&](int v) -> const ScreenVertex& {
    ScreenVertex& s = screen[static_cast<std::size_t>(v)];
    if (is_projected[static_cast<std::size_t>(v)]) return s;
    const Eigen::Vector3d q = axes * mesh.V.row(v).transpose();
    s.position = {0.5 * options.width + (q.x() - centre_x) * scale,
                  0.5 * options.height - (q.y() - centre_y) * scale, q.z()};
    const Eigen::Vector3d normal = normals.row(v).transpose();
    const double length = normal.norm();
    const double lambert = length > 0.0 ? std::abs(normal.dot(toward)) / length : 0.0;
    const Eigen::Vector3d base =
        colours.rows() == n ? Eigen::Vector3d(colours.row(v).cast<double>().transpose() / 255.0)
                            : options.base_colour;
    s.colour = base * (ambient + (1.0 - ambient) * lambert);
    is_projected[static_cast<std::size_t>(v)] = true;
    return s;
  };

  for (const int f : faces) {
    const auto corners = mesh.face(f);
    for (std::size_t k = 1; k + 1 < corners.size(); ++k) {
      rasterizer.draw_triangle(project(corners[0]), project(corners[k]), project(corners[k + 1]));
    }
  }
  return rasterizer.image();
}

Image side_by_side(const Image& left, const Image& right) {
  if (left.height != right.height) {
    throw InvalidInputError("side_by_side: heights " + std::to_string(left.height) + " and " +
                            std::to_string(right.height) + " differ");
  }
  Image both(left.width + right.width, left.height, Rgb{});
  for (int y = 0; y < left.height; ++y) {
    for (int x = 0; x < left.width; ++x) both.set_pixel(x, y, left.pixel(x, y));
    for (int x = 0; x < right.width; ++x) both.set_pixel(left.width + x, y, right.pixel(x, y));
  }
  return both;
}

}  // namespace facerelay::render
