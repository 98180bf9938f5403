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

/// Reads the 3D points of a C3D file into a marker take.
///
/// Integer files store each coordinate as an int16 count of |POINT:SCALE| units; float
/// files (negative POINT:SCALE) store 32-bit reals. Positions are kept in the file's
/// POINT:UNITS ("mm", "cm", "m" or their spelled-out names; missing or blank means mm).
/// Each sample's fourth word (the residual and camera mask, a float holding the integer
/// word's value in float files) is negative for a missing marker: only that, or a
/// non-finite float coordinate, makes a sample invalid (`valid` 0, position NaN); a
/// sample at (0, 0, 0) with residual 0 stays valid. Analog samples between frames are
/// skipped. POINT:LABELS (then LABELS2, LABELS3, ...) may hold more names than
/// POINT:USED; only the first POINT:USED are taken; missing or empty labels get a
/// generated 1-based name ("P12" for the 12th point), and a repeated label gets the
/// suffix "_<n>" (n the 1-based point number) so that names stay unique. The frame
/// count is TRIAL:ACTUAL_END_FIELD - ACTUAL_START_FIELD + 1 when both are present
/// (takes past 65535 frames), else POINT:FRAMES, else the header's frame range.
/// Frame f's time is f / POINT:RATE (from frame 0, whatever the header's first frame
/// number); timecodes are unknown (empty optionals); every frame is marked present.
/// \throw IoError when the file cannot be read.
/// \throw InvalidInputError naming the file and what is wrong: not a C3D file (key byte
///        not 0x50), an unknown processor type, a truncated header, parameter or data
///        section, a parameter section past the end of the file, an unknown parameter
///        type, a missing POINT:USED or POINT:RATE, a non-positive rate, an unknown
///        POINT:UNITS, a header that disagrees with POINT:USED, POINT:DATA_START or the
///        sign of POINT:SCALE.
Take read_c3d(const std::filesystem::path& path);

/// Writes the markers of `take` as a C3D file (no analog data): a header, a parameter
/// section with the POINT group (USED, SCALE, RATE, FRAMES, UNITS, LABELS,
/// DESCRIPTIONS, DATA_START), an empty ANALOG group and the TRIAL group's 32-bit frame
/// range, then the points. Labels are as wide as the longest marker name; more than 255
/// markers continue in LABELS2, LABELS3, .... Float files use POINT:SCALE -1; integer
/// files round each coordinate to the nearest multiple of `integer_scale`. A missing
/// marker (invalid sample or lost frame) is written as (0, 0, 0) with residual -1, a
/// present one with residual 0. The rate is stored as a 32-bit real. On DEC, reals below
/// 2^-128 in magnitude are written as zero.
/// \throw InvalidInputError when the take fails Take::check, has no markers, a marker
///        name longer than 255 characters, a non-positive `integer_scale`, or a value
///        that does not fit the integer range at the chosen scale or a 32-bit real.
/// \throw IoError when the file cannot be written.
void write_c3d(const std::filesystem::path& path, const Take& take,
               const C3dWriteOptions& options = {});

}  // namespace facerelay
