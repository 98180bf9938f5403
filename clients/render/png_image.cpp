#include "clients/render/png_image.h"

#include <png.h>

#include <cstring>
#include <string>

#include "core/errors.h"

namespace facerelay::render {

// libpng's simplified API (png_image, libpng 1.6) keeps its setjmp error handling inside
// the library and reports failures in png_image::message, so no longjmp crosses C++ frames.

void write_png(const std::filesystem::path& path, const Image& image) {
  if (image.width <= 0 || image.height <= 0 ||
      image.rgb.size() != static_cast<std::size_t>(image.width) * image.height * 3) {
    throw InvalidInputError(
        "write_png: picture " + std::to_string(image.width) + "x" + std::to_string(image.height) +
        " with " + std::to_string(image.rgb.size()) + " bytes for '" + path.string() + "'");
  }
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  png.width = static_cast<png_uint_32>(image.width);
  png.height = static_cast<png_uint_32>(image.height);
  png.format = PNG_FORMAT_RGB;
  if (!png_image_write_to_file(&png, path.string().c_str(), 0, image.rgb.data(), 0, nullptr)) {
    const std::string message = png.message;
    png_image_free(&png);
    throw IoError("write_png: cannot write '" + path.string() + "': " + message);
  }
}

Image read_png(const std::filesystem::path& path) {
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&png, path.string().c_str())) {
    const std::string message = png.message;
    png_image_free(&png);
    throw IoError("read_png: cannot read '" + path.string() + "': " + message);
  }
  png.format = PNG_FORMAT_RGB;  // grey, palette, alpha and 16-bit converted to 8-bit RGB
  Image image(static_cast<int>(png.width), static_cast<int>(png.height), Rgb{});
  if (!png_image_finish_read(&png, nullptr, image.rgb.data(), 0, nullptr)) {
    const std::string message = png.message;
    png_image_free(&png);
    throw IoError("read_png: cannot decode '" + path.string() + "': " + message);
  }
  return image;
}

}  // namespace facerelay::render
