#pragma once
// The one in-memory take that every take reader (C3D, TRC, Live Link Face CSV)
// produces and every writer and the face kit consume.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/units.h"

namespace facerelay {

/// SMPTE-style timecode of one frame. `frames` counts at `base_rate` frames per second
/// (Live Link Face uses a 60 fps base whatever the take's rate); `subframe` is the
/// fraction of a frame, in [0, 1).
struct Timecode {
  int hours = 0;
  int minutes = 0;
  int seconds = 0;
  int frames = 0;
  double subframe = 0.0;
  int base_rate = 60;

  /// Seconds since midnight.
  double seconds_of_day() const {
    return hours * 3600.0 + minutes * 60.0 + seconds + (frames + subframe) / base_rate;
  }
  friend bool operator==(const Timecode&, const Timecode&) = default;
};

/// A recorded take. Marker takes (C3D, TRC) fill `marker_names` and `positions`;
/// face-tracking takes (Live Link Face) fill `channel_names` and `channels` (blendshape
/// weights, head and eye angles) and leave the markers empty. A take may hold both.
///
/// Frame f, marker m: `positions[f * marker_count() + m]`, valid when
/// `valid[f * marker_count() + m]` is non-zero; an invalid position's value is
/// unspecified (readers write NaN). Frame f, channel c: `channels[f * channel_count() + c]`;
/// `frame_valid[f]` is zero when the whole frame was lost (Live Link Face's
/// `timecode,0` rows: tracking lost, a gap rather than an error).
struct Take {
  double rate_hz = 0.0;              ///< nominal frame rate
  Units units = Units::Millimetres;  ///< units of `positions`
  std::vector<std::string> marker_names;
  std::vector<std::string> channel_names;

  std::vector<double> timestamps_s;  ///< #frames capture times in seconds, from frame 0
  std::vector<std::optional<Timecode>> timecodes;  ///< #frames, empty optional where unknown
  std::vector<std::uint8_t> frame_valid;           ///< #frames, 0 where the frame was lost

  std::vector<Eigen::Vector3d> positions;  ///< #frames × #markers
  std::vector<std::uint8_t> valid;         ///< #frames × #markers
  std::vector<double> channels;            ///< #frames × #channels

  std::size_t frame_count() const { return timestamps_s.size(); }
  std::size_t marker_count() const { return marker_names.size(); }
  std::size_t channel_count() const { return channel_names.size(); }

  const Eigen::Vector3d& position(std::size_t frame, std::size_t marker) const {
    return positions[frame * marker_count() + marker];
  }
  bool is_valid(std::size_t frame, std::size_t marker) const {
    return frame_valid[frame] != 0 && valid[frame * marker_count() + marker] != 0;
  }
  double channel(std::size_t frame, std::size_t c) const {
    return channels[frame * channel_count() + c];
  }
  /// Index of the named marker, or -1 when the take has none of that name.
  int marker_index(const std::string& name) const;
  /// Index of the named channel, or -1.
  int channel_index(const std::string& name) const;

  /// Throws InvalidInputError naming the first inconsistency (array sizes that do not
  /// match the counts, a non-positive rate, duplicate names).
  void check() const;
};

/// Converts the take's positions to `to`: every position (valid or not) is multiplied
/// by unit_scale(take.units, to), and take.units becomes `to`. Nothing changes when the
/// take is already in `to`.
void convert_units(Take& take, Units to);

}  // namespace facerelay
