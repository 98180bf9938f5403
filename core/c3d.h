#pragma once
// C3D files (the motion-capture industry's binary format), read and written by hand:
// no Debian package provides a reader. Implements the parts a marker take needs: the
// header, the parameter section (groups and parameters of any type), 3D point data in
// integer or float form, for Intel, DEC and SGI/MIPS processors.

#include <filesystem>

#include "core/take.h"

namespace facerelay {

/// The processor a C3D file was written for: byte order and float format.
enum class C3dProcessor { Intel = 84, Dec = 85, Mips = 86 };

struct C3dWriteOptions {
  C3dProcessor processor = C3dProcessor::Intel;  ///< byte order / float format
  bool is_float = true;  ///< float point data (exact); integer scales by `integer_scale`
  /// POINT:SCALE for integer files: units per integer step (positive). Ignored for float.
  double integer_scale = 0.01;
};

/// Reads the 3D points of a C3D file into a marker take. Point coordinates are scaled
/// by POINT:SCALE (integer files) and kept in the file's POINT:UNITS; the residual
/// word's sign (negative: invalid marker) sets the validity flag. POINT:LABELS may hold
/// more names than POINT:USED; only the first POINT:USED are taken; empty labels get
/// a generated name ("P12"). Frame times come from POINT:RATE and the first frame.
/// \throw IoError when the file cannot be read.
/// \throw InvalidInputError naming what is wrong: not a C3D file (key byte not 0x50),
///        an unknown processor type, a truncated header, parameter or data section,
///        a missing POINT:USED or POINT:RATE, inconsistent header and parameters.
Take read_c3d(const std::filesystem::path& path);

/// Writes the markers of `take` as a C3D file (no analog data).
/// \throw InvalidInputError when the take has no markers, or positions do not fit
///        the integer range at the chosen scale.
/// \throw IoError when the file cannot be written.
void write_c3d(const std::filesystem::path& path, const Take& take,
               const C3dWriteOptions& options = {});

}  // namespace facerelay
