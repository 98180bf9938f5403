#pragma once
// TRC files (Motion Analysis / OpenSim tab-separated marker text), read and written.
//
// Layout (tab-separated; the optical takes in data/takes/optical/ are examples):
//   line 1: PathFileType  4  (X/Y/Z)  <file name>
//   line 2: DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  ...
//   line 3: 60  60  1590  41  cm  60  1  1590
//   line 4: Frame#  Time  <name 1>  ""  ""  <name 2>  ""  ""  ...
//   line 5: ""  ""  X1  Y1  Z1  X2  Y2  Z2  ...
//   line 6: blank
//   then one row a frame: 1  0.00000  <x y z of every marker>

#include <filesystem>

#include "core/take.h"

namespace facerelay {

/// Reads a TRC take. Empty coordinate fields are missing markers (invalid); a row with
/// fewer fields than the header promises is an error. Units from the header's Units
/// column; times from the Time column.
///
/// Details: the rate is the header's DataRate; timestamps are the Time column minus the
/// first row's time (so frame 0 is at 0 s); timecodes are unknown (empty) and every
/// frame is valid. Units "mm", "cm" or "m". Marker names are the non-empty fields after
/// `Frame#` and `Time` on the fourth line (one name per X/Y/Z triple) and must number
/// NumMarkers; the data rows must number NumFrames. A marker whose three fields are all
/// empty (or all "NaN") is missing: valid = 0, position NaN. CRLF line ends, trailing
/// tabs, blank lines between the header and the data and at the end are accepted.
/// \throw IoError when it cannot be read.
/// \throw InvalidInputError naming the file, line and field when malformed (header
///        counts that disagree with the data, a non-numeric field, an unknown unit).
Take read_trc(const std::filesystem::path& path);

/// Writes the markers of `take` as TRC (invalid markers as empty fields), in the layout
/// above: DataRate = CameraRate = OrigDataRate = `take.rate_hz`, OrigDataStartFrame 1,
/// Frame# counting from 1, Time = `timestamps_s`. Numbers are written as the shortest
/// fixed-notation decimal that reads back as the same double, so
/// `read_trc(write_trc(t))` reproduces every position, time and validity flag exactly
/// (for a take whose first timestamp is 0). Frames with `frame_valid` 0 are written with
/// all markers empty. Channels are not written.
/// \throw InvalidInputError when the take is inconsistent (Take::check), has no
///        markers, or a valid marker's position is not finite.
/// \throw IoError when the file cannot be written.
void write_trc(const std::filesystem::path& path, const Take& take);

}  // namespace facerelay
