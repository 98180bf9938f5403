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
///
/// Details: FF is the frame at 60 fps (0–59) and `.mmm` the fraction of a frame
/// (`13:13:04:31.652` is 13 h 13 min 4 s + 31.652 / 60 s; a 30 Hz take steps by about two
/// frames a row); the fraction may be absent or have up to 9 digits. Timestamps are
/// seconds after the first row's timecode, counting a step back of more than 12 hours as
/// a pass through midnight; any other step back is an error. The rate is 1 / the median
/// step between successive rows (lost rows included), snapped to the nearest of 24, 25,
/// 30, 50 and 60 Hz when within 2 % of it (so 29.97 reads as 30), else kept as measured.
/// A normal row has 2 + #names fields and its BlendShapeCount equals #names. The take
/// has no markers. CRLF line ends, a UTF-8 byte-order mark and blank lines at the end
/// are accepted.
/// \throw IoError when it cannot be read.
/// \throw InvalidInputError naming the file and line: a bad header, a bad timecode,
///        a row with a wrong field count, a non-numeric value, a BlendShapeCount that
///        is not #names, a timecode that goes back, fewer than two rows (no rate).
Take read_live_link_csv(const std::filesystem::path& path);

/// Writes a take's channels as a Live Link Face CSV (lost frames as `timecode,0`).
///
/// Header `Timecode,BlendShapeCount,<channel names>`; each valid frame's row is its
/// timecode, #channels and the channel values as the shortest decimal that reads back
/// exactly. Timecodes are written as `HH:MM:SS:FF.mmm` on a 60 fps base, from
/// `take.timecodes` where known, else from `timestamps_s` counted from midnight; so
/// `read_live_link_csv(write_live_link_csv(t))` reproduces channels, frame validity,
/// timecodes with millisecond-of-a-frame fractions, and the timestamps derived from
/// them. Markers are not written.
/// \throw InvalidInputError when the take is inconsistent (Take::check), has no
///        channels, a channel name holds a comma or line break, or a valid frame holds
///        a non-finite value.
/// \throw IoError when the file cannot be written.
void write_live_link_csv(const std::filesystem::path& path, const Take& take);

/// One ARKit channel driving one ICT expression: the expression's weight is the
/// channel's value (factor 1).
struct ExpressionDrive {
  std::string arkit;       ///< ARKit name as in the CSV header, e.g. "EyeBlinkLeft"
  std::string expression;  ///< ICT expression name, e.g. "eyeBlink_L"
};

/// The ARKit → ICT mapping: EyeBlinkLeft → eyeBlink_L and so on for sided names;
/// BrowInnerUp and CheekPuff drive both sides (two entries each); JawLeft, JawRight,
/// MouthLeft, MouthRight map to the unsided jawLeft, jawRight, mouthLeft, mouthRight;
/// TongueOut and the head and eye angles have no shape and are absent.
/// 53 entries from 51 ARKit names, one per ICT-FaceKit expression, in the order of the
/// Live Link Face header.
const std::vector<ExpressionDrive>& arkit_to_ict();

}  // namespace facerelay
