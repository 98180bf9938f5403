#pragma once
// How accuracy is measured (SPEC.md): a remapped surface against the true surface of
// the target, frame by frame, summarised as relative RMS error, vertex error
// percentiles and the lip-gap error.

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace facerelay {

/// A fixed-bin histogram of non-negative values for percentiles over a long take in
/// bounded memory: `bin_count` bins of width `bin_width` from 0, plus an overflow count
/// for values at or beyond `bin_count · bin_width`. The smallest and largest values are
/// kept exactly.
///
/// Precision: a percentile inside the binned range is within `bin_width / 2` of the
/// nearest-rank percentile of the values added (the bin's centre, clamped to the exact
/// minimum and maximum, so a set of equal values gives that value exactly). A percentile
/// whose rank falls in the overflow is reported as the maximum (an upper bound).
class ErrorHistogram {
 public:
  /// \throw InvalidInputError when bin_width is not positive and finite or bin_count is 0.
  ErrorHistogram(double bin_width, std::size_t bin_count);

  /// Adds one value. A negative or NaN value is only counted (see rejected_count()) and
  /// left out of the percentiles.
  void add(double value);

  std::size_t count() const { return count_; }                    ///< values binned (not NaN)
  std::size_t rejected_count() const { return rejected_count_; }  ///< NaN or negative values
  double min() const { return min_; }                             ///< NaN when empty
  double max() const { return max_; }                             ///< NaN when empty

  /// The nearest-rank p-th percentile: the value of rank ⌈p · count⌉ (at least 1) in
  /// ascending order, to the precision above. NaN when empty.
  /// \throw InvalidInputError when p is not in [0, 1].
  double percentile(double p) const;

 private:
  double bin_width_;
  std::vector<std::uint64_t> bins_;
  std::uint64_t overflow_ = 0;
  std::size_t count_ = 0;
  std::size_t rejected_count_ = 0;
  double min_;
  double max_;
};

/// An inclusive range of vertex indices.
struct VertexRange {
  int first = 0;
  int last = -1;  ///< inclusive; last < first is empty
};

/// What AccuracyAccumulator measures. Defaults are the ICT-FaceKit topology's.
struct AccuracyOptions {
  /// The narrow face area (ICT vertices 0–6705): rel_rms_narrow.
  VertexRange narrow{0, 6705};
  /// The whole skin (ICT face and head, 0–11247): rel_rms_skin, and the vertices whose
  /// errors the percentiles p95_mm and max_mm run over.
  VertexRange skin{0, 11247};
  /// Millimetres per unit of the positions (the ICT model is in cm: 10).
  double millimetres_per_unit = 10.0;
  /// The inner upper- and lower-lip centre vertices (ICT 5533 and 5517); -1 for either
  /// disables the lip-gap figures.
  int upper_lip_vertex = 5533;
  int lower_lip_vertex = 5517;
  /// Histogram of vertex errors and lip-gap errors: bin width and range, mm.
  double histogram_bin_mm = 0.001;
  double histogram_range_mm = 100.0;
};

/// The figures of one method over the frames of one evaluation. Relative RMS errors are
/// on displacements from the rest pose, so that doing nothing (p = rest) scores 1.
struct Accuracy {
  std::string method;
  std::size_t frames = 0;       ///< frames accumulated
  double rel_rms_narrow = 0.0;  ///< sqrt(Σ|p − g|² / Σ|g − rest|²) over the narrow range
  double rel_rms_skin = 0.0;    ///< the same over the skin range
  double p95_mm = 0.0;          ///< 95th percentile of |p − g| over (frame, skin vertex), mm
  double max_mm = 0.0;          ///< maximum of |p − g| over (frame, skin vertex), mm
  double lip_gap_p50_mm = 0.0;  ///< median over frames of |gap(p) − gap(g)|, mm
  double lip_gap_p95_mm = 0.0;  ///< 95th percentile of the same, mm

  /// One JSON object: {"method": …, "frames": …, "rel_rms_narrow": …, "rel_rms_skin": …,
  /// "p95_mm": …, "max_mm": …, "lip_gap_p50_mm": …, "lip_gap_p95_mm": …}. A NaN figure
  /// is written as null.
  std::string to_json() const;
};

/// Accumulates a method's error over a take, frame by frame, in bounded memory.
///
/// For predicted positions p, true positions g and the target's rest positions r
/// (all #V by 3), over every frame added:
///
///     rel_rms(S) = sqrt(Σ_f Σ_{v∈S} |p − g|² / Σ_f Σ_{v∈S} |g − r|²),
///
/// the per-(frame, vertex) errors |p − g| over the skin range in mm (percentile
/// precision: ErrorHistogram with the options' bins), and per frame the lip-gap error
/// | |p_u − p_l| − |g_u − g_l| | in mm between the upper- and lower-lip vertices. A
/// relative RMS with a zero denominator (the truth never moved) is NaN; figures of an
/// accumulator with no frame are NaN.
class AccuracyAccumulator {
 public:
  /// \param rest #V by 3 rest positions of the target
  /// \throw InvalidInputError when a range or a lip vertex is not within [0, #V), the
  ///        unit factor is not positive, or the histogram options are not positive.
  explicit AccuracyAccumulator(Vertices rest, AccuracyOptions options = {});

  /// Adds one frame.
  /// \param predicted #V by 3
  /// \param truth #V by 3
  /// \throw InvalidInputError when either is not #V by 3.
  void add_frame(const Vertices& predicted, const Vertices& truth);

  std::size_t frame_count() const { return frames_; }
  /// The figures so far, named `method`.
  Accuracy result(const std::string& method) const;

 private:
  Vertices rest_;
  AccuracyOptions options_;
  std::size_t frames_ = 0;
  double narrow_error_ = 0.0;
  double narrow_motion_ = 0.0;
  double skin_error_ = 0.0;
  double skin_motion_ = 0.0;
  ErrorHistogram vertex_errors_;
  ErrorHistogram lip_gap_errors_;
};

}  // namespace facerelay
