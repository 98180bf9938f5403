// facerelay-render: looks at meshes. Renders a mesh (OBJ, or PLY with per-vertex colours),
// optionally with the positions of a vertex-only OBJ or of one frame of an FRVC vertex
// cache, through an orthographic camera into a PNG; or two meshes side by side.
//
// Exit status: 0 on success, 1 when a file fails, 2 on a usage error.

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "clients/render/png_image.h"
#include "clients/render/rasterizer.h"
#include "core/errors.h"
#include "core/obj.h"
#include "core/ply.h"
#include "core/vertex_cache.h"

namespace {

namespace fs = std::filesystem;
using namespace facerelay;
using namespace facerelay::render;

constexpr const char* kUsage = R"(usage:
  facerelay-render MESH.{obj,ply} --out FILE.png [options]

options (defaults in brackets):
  --out FILE.png            the picture to write
  --positions FILE.obj      take the vertex positions from this OBJ (vertex lines are
                            enough, e.g. an ICT expression shape); same vertex count
  --cache FILE.frvc         take the vertex positions from a frame of this vertex cache
  --frame N                 the cache frame, 0-based [0]
  --view V                  front, left, right or three-quarter [front]; the model is +Y
                            up, +Z forward; left looks at the subject's left cheek (+X)
  --size WxH                picture size in pixels, per mesh [800x800]
  --crop x0,y0,x1,y1        the view-plane rectangle to show, model units, in the view's
                            (right, up) axes (front: x, y) [the drawn faces' bounds]
  --only-vertices A-B       draw only faces whose corners all lie in [A, B]
                            (e.g. 0-11247, the ICT face and head skin)
  --compare OTHER           render OTHER (OBJ or PLY; with no faces it takes MESH's)
                            to the right of MESH, same camera and framing
Colours: a PLY's per-vertex colours when it has them, else light grey.
)";

/// A command line that cannot be run: printed with the usage, exit status 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

std::string lower_extension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

/// A mesh and its per-vertex colours (empty when the file has none).
struct ColouredMesh {
  PolygonMesh mesh;
  VertexColours colours;
};

ColouredMesh read_mesh(const fs::path& path) {
  const std::string ext = lower_extension(path);
  ColouredMesh m;
  if (ext == ".obj") {
    m.mesh = read_obj(path);
  } else if (ext == ".ply") {
    m.mesh = read_ply(path, &m.colours);
  } else {
    throw InvalidInputError("unknown mesh format '" + ext + "' of '" + path.string() +
                            "' (expected .obj or .ply)");
  }
  return m;
}

void replace_positions(PolygonMesh& mesh, Vertices positions, const std::string& source) {
  if (positions.rows() != mesh.V.rows()) {
    throw InvalidInputError(source + " has " + std::to_string(positions.rows()) +
                            " vertices, the mesh has " + std::to_string(mesh.V.rows()));
  }
  mesh.V = std::move(positions);
}

template <typename T>
T parse_integer(const std::string& option, std::string_view text) {
  T value{};
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end) {
    throw UsageError("option " + option + " needs a non-negative integer, got '" +
                     std::string(text) + "'");
  }
  return value;
}

/// Splits `text` at each `separator`.
std::vector<std::string_view> split(std::string_view text, char separator) {
  std::vector<std::string_view> parts;
  for (std::size_t start = 0;;) {
    const std::size_t at = text.find(separator, start);
    parts.push_back(text.substr(start, at == std::string_view::npos ? at : at - start));
    if (at == std::string_view::npos) return parts;
    start = at + 1;
  }
}

View parse_view(const std::string& text) {
  if (text == "front") return View::Front;
  if (text == "left") return View::Left;
  if (text == "right") return View::Right;
  if (text == "three-quarter") return View::ThreeQuarter;
  throw UsageError("option --view needs front, left, right or three-quarter, got '" + text + "'");
}

std::array<int, 2> parse_size(const std::string& text) {
  const auto parts = split(text, 'x');
  if (parts.size() != 2) throw UsageError("option --size needs WxH, got '" + text + "'");
  const int w = parse_integer<int>("--size", parts[0]);
  const int h = parse_integer<int>("--size", parts[1]);
  if (w <= 0 || h <= 0 || w > 16384 || h > 16384) {
    throw UsageError("option --size needs 1..16384 pixels each way, got '" + text + "'");
  }
  return {w, h};
}

ViewRect parse_crop(const std::string& text) {
  const auto parts = split(text, ',');
  if (parts.size() != 4) throw UsageError("option --crop needs x0,y0,x1,y1, got '" + text + "'");
  std::array<double, 4> v{};
  for (std::size_t i = 0; i < 4; ++i) {
    const char* end = parts[i].data() + parts[i].size();
    const auto [ptr, ec] = std::from_chars(parts[i].data(), end, v[i]);
    if (ec != std::errc() || ptr != end) {
      throw UsageError("option --crop needs four numbers, got '" + text + "'");
    }
  }
  if (!(v[2] > v[0]) || !(v[3] > v[1])) {
    throw UsageError("option --crop needs x0 < x1 and y0 < y1, got '" + text + "'");
  }
  return {v[0], v[1], v[2], v[3]};
}

std::array<int, 2> parse_range(const std::string& text) {
  const auto parts = split(text, '-');
  if (parts.size() != 2) throw UsageError("option --only-vertices needs A-B, got '" + text + "'");
  const int first = parse_integer<int>("--only-vertices", parts[0]);
  const int last = parse_integer<int>("--only-vertices", parts[1]);
  if (last < first) throw UsageError("option --only-vertices needs A <= B, got '" + text + "'");
  return {first, last};
}

/// The mesh path and the `--name value` / `--name=value` pairs; every name must be known.
std::map<std::string, std::string> parse_options(const std::vector<std::string>& args,
                                                 const std::vector<std::string>& known,
                                                 std::optional<std::string>& mesh) {
  std::map<std::string, std::string> options;
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string name = args[i];
    if (name.rfind("--", 0) != 0) {
      if (mesh) throw UsageError("unexpected argument '" + name + "'");
      mesh = name;
      continue;
    }
    std::optional<std::string> value;
    if (const auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    if (std::find(known.begin(), known.end(), name) == known.end()) {
      throw UsageError("unknown option '" + name + "'");
    }
    if (!value) {
      if (i + 1 >= args.size()) throw UsageError("option " + name + " needs a value");
      value = args[++i];
    }
    if (options.count(name)) throw UsageError("option " + name + " given twice");
    options[name] = *value;
  }
  return options;
}

ViewRect union_of(const ViewRect& a, const ViewRect& b) {
  return {std::min(a.x0, b.x0), std::min(a.y0, b.y0), std::max(a.x1, b.x1), std::max(a.y1, b.y1)};
}

int run(const std::vector<std::string>& args) {
  std::optional<std::string> mesh_arg;
  const auto options = parse_options(args,
                                     {"--out", "--positions", "--cache", "--frame", "--view",
                                      "--size", "--crop", "--only-vertices", "--compare"},
                                     mesh_arg);
  if (!mesh_arg) throw UsageError("no mesh given");
  if (!options.count("--out")) throw UsageError("--out FILE.png is needed");
  if (options.count("--positions") && options.count("--cache")) {
    throw UsageError("--positions and --cache both replace the positions; give one");
  }
  if (options.count("--frame") && !options.count("--cache")) {
    throw UsageError("--frame needs --cache");
  }

  RenderOptions render_options;
  if (options.count("--view")) render_options.view = parse_view(options.at("--view"));
  if (options.count("--size")) {
    const auto [w, h] = parse_size(options.at("--size"));
    render_options.width = w;
    render_options.height = h;
  }
  if (options.count("--crop")) render_options.crop = parse_crop(options.at("--crop"));
  if (options.count("--only-vertices")) {
    render_options.vertex_range = parse_range(options.at("--only-vertices"));
  }

  ColouredMesh main_mesh = read_mesh(*mesh_arg);
  if (options.count("--positions")) {
    const fs::path path = options.at("--positions");
    replace_positions(main_mesh.mesh, read_obj_vertices(path), "'" + path.string() + "'");
  } else if (options.count("--cache")) {
    const fs::path path = options.at("--cache");
    const auto frame = options.count("--frame")
                           ? parse_integer<std::uint32_t>("--frame", options.at("--frame"))
                           : 0u;
    replace_positions(main_mesh.mesh, read_vertex_cache_frame(path, frame),
                      "frame " + std::to_string(frame) + " of '" + path.string() + "'");
  }

  std::optional<ColouredMesh> other;
  if (options.count("--compare")) {
    other = read_mesh(options.at("--compare"));
    if (other->mesh.face_count() == 0) {
      if (other->mesh.vertex_count() != main_mesh.mesh.vertex_count()) {
        throw InvalidInputError("'" + options.at("--compare") + "' has no faces and " +
                                std::to_string(other->mesh.vertex_count()) +
                                " vertices, so it cannot take the faces of a mesh of " +
                                std::to_string(main_mesh.mesh.vertex_count()));
      }
      other->mesh.corners = main_mesh.mesh.corners;
      other->mesh.offsets = main_mesh.mesh.offsets;
    }
    if (!render_options.crop) {
      render_options.crop =
          union_of(framing(main_mesh.mesh, render_options), framing(other->mesh, render_options));
    }
  }

  Image image = render_mesh(main_mesh.mesh, render_options, main_mesh.colours);
  if (other) image = side_by_side(image, render_mesh(other->mesh, render_options, other->colours));
  const fs::path out = options.at("--out");
  write_png(out, image);
  std::cout << "facerelay-render: wrote " << out.string() << " (" << image.width << "x"
            << image.height << ")\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    std::cout << kUsage;
    return args.empty() ? 2 : 0;
  }
  try {
    return run(args);
  } catch (const UsageError& e) {
    std::cerr << "facerelay-render: " << e.what() << "\n" << kUsage;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "facerelay-render: " << e.what() << "\n";
    return 1;
  }
}
