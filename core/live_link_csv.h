#pragma once
// Live Link Face CSV takes (Epic's iPhone app, ARKit face tracking), and the mapping
// from ARKit blendshape names to the ICT-FaceKit expression names.

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "core/take.h"

namespace facerelay {

/// Reads a Live Link Face CSV: header `Timecode,BlendShapeCount,<61 names>` (also the
/// `BlendshapeCount` spelling), one row per frame. The channels of the take are the
/// header's names (ARKit names: EyeBlinkLeft, …, TongueOut, HeadYaw, …). Timecodes
/// `HH:MM:SS:FF.mmm` count frames on a 60 fps base; timestamps are seconds since the
/// first row; the rate is estimated from the timecodes (30 or 60 Hz in practice) as the
/// median step. A row holding only `timecode,0` is a lost-tracking frame:
/// frame_valid = 0 and channels NaN; it is a gap, not an error.
/// \throw IoError when it cannot be read.
/// \throw InvalidInputError naming the file and line: a bad header, a bad timecode,
///        a row with a wrong field count, a non-numeric value.
Take read_live_link_csv(const std::filesystem::path& path);

/// Writes a take's channels as a Live Link Face CSV (lost frames as `timecode,0`).
void write_live_link_csv(const std::filesystem::path& path, const Take& take);

/// One ARKit channel driving one ICT expression with a weight factor.
struct ExpressionDrive {
  std::string arkit;       ///< ARKit name as in the CSV header, e.g. "EyeBlinkLeft"
  std::string expression;  ///< ICT expression name, e.g. "eyeBlink_L"
};

/// The ARKit → ICT mapping: EyeBlinkLeft → eyeBlink_L and so on for sided names;
/// BrowInnerUp and CheekPuff drive both sides (two entries each); JawLeft, JawRight,
/// MouthLeft, MouthRight map to the unsided jawLeft, jawRight, mouthLeft, mouthRight;
/// TongueOut and the head and eye angles have no shape and are absent.
const std::vector<ExpressionDrive>& arkit_to_ict();

}  // namespace facerelay
