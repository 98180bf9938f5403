#pragma once
// PNG files of rendered pictures, written and read with libpng (8-bit RGB).

#include <filesystem>

#include "clients/render/rasterizer.h"

namespace facerelay::render {

/// Writes `image` as an 8-bit RGB PNG.
/// \pre image.rgb.size() == image.width * image.height * 3
/// \throw InvalidInputError when the picture is empty or its buffer has the wrong size.
/// \throw IoError naming the file when it cannot be written.
void write_png(const std::filesystem::path& path, const Image& image);

/// Reads a PNG of any colour type and bit depth as 8-bit RGB (grey and palette
/// expanded, 16-bit reduced, alpha removed by libpng).
/// \throw IoError naming the file when it cannot be read or is not a PNG.
Image read_png(const std::filesystem::path& path);

}  // namespace facerelay::render
