#pragma once
// Gap filling: a missing marker (dropped, flagged invalid, or arriving as NaN or
// infinity) is moved with its neighbours, so that the face never snaps
// (SPEC.md, "Markers drop out, flip, arrive late or out of order, or come as NaN").

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "core/mesh.h"

namespace facerelay {

/// Options of GapFiller and gap_fill.
struct GapFillOptions {
  /// Nearest-marker rings: ring r holds the markers ranked r·k … (r+1)·k − 1 by
  /// neutral distance, k = this value. Also used for markers the key mesh leaves
  /// without neighbours. Default 4.
  int neighbours_per_ring = 4;
  /// How many rings are tried, innermost first, before a marker falls back to zero
  /// motion (its neutral position). With a key mesh ring r is the set of markers r + 1
  /// edges away. Default 3.
  int ring_count = 3;
};

/// Fills missing markers from their neighbours' motion on the neutral:
///
///   motion(m) = Σ_{j ∈ ring, j valid} w_mj (x_j − n_j) / Σ_{j ∈ ring, j valid} w_mj,
///   w_mj = 1 / |n_m − n_j|,     x_m ← n_m + motion(m)
///
/// over the innermost ring of m that holds a valid marker; when none does, x_m ← n_m.
/// Only markers that arrived valid are used as sources, so the result does not depend
/// on the order of the markers. Positions should be in the head frame (after
/// HeadStabilizer::to_head_frame): a neighbour's motion is then face motion only.
///
/// Built once (neighbour rings and weights precomputed); fill() does not allocate.
class GapFiller {
 public:
  /// Rings from the nearest markers on the neutral.
  /// \param neutral #M neutral marker positions, in the frame's units
  /// \throw InvalidInputError when a neutral position is not finite or an option is not
  ///        positive.
  explicit GapFiller(std::span<const Eigen::Vector3d> neutral, const GapFillOptions& options = {});

  /// Rings from the key mesh: ring r of m is the set of markers r + 1 key edges away.
  /// A marker in no key triangle gets nearest-marker rings.
  /// \param key_triangles #T by 3 marker indices (the layout's key mesh)
  /// \throw InvalidInputError as above, or when a key triangle's index is out of range.
  GapFiller(std::span<const Eigen::Vector3d> neutral, const Triangles& key_triangles,
            const GapFillOptions& options = {});

  /// Fills, in place, every marker whose flag is zero or whose position is not finite.
  /// \param positions #M marker positions of one frame; filled ones are overwritten
  /// \param validity  #M flags, non-zero where valid; empty for all valid
  /// \returns how many markers were filled (see filled() for which)
  /// \throw InvalidInputError when the sizes are not #M.
  std::size_t fill(std::span<Eigen::Vector3d> positions,
                   std::span<const std::uint8_t> validity = {});

  /// #M flags of the last fill(): 1 where the marker was filled.
  const std::vector<std::uint8_t>& filled() const { return filled_; }
  /// Of the markers filled by the last fill(), how many found no valid neighbour in
  /// any ring and were set to their neutral position.
  std::size_t neutral_fallback_count() const { return neutral_fallback_count_; }
  std::size_t marker_count() const { return neutral_.size(); }
  /// The neighbours of ring r of marker m, and their (unnormalised) weights w_mj.
  std::span<const int> ring(std::size_t m, std::size_t r) const;
  std::span<const double> ring_weights(std::size_t m, std::size_t r) const;
  std::size_t ring_count() const { return ring_count_; }

 private:
  void add_nearest_rings(std::size_t m, const GapFillOptions& options);
  void add_ring(std::size_t m, std::span<const int> neighbours);

  std::vector<Eigen::Vector3d> neutral_;
  std::size_t ring_count_ = 0;
  // Rings flat, R = ring_count_ per marker: ring r of marker m is the entries
  // ring_begin_[m·R + r] … ring_begin_[m·R + r + 1] − 1 of neighbour_ and weight_.
  std::vector<std::size_t> ring_begin_;
  std::vector<int> neighbour_;
  std::vector<double> weight_;
  std::vector<std::uint8_t> is_source_;  ///< scratch of fill()
  std::vector<std::uint8_t> filled_;
  std::size_t neutral_fallback_count_ = 0;
};

/// One-off gap fill with nearest-marker rings (builds a GapFiller; use one directly for
/// repeated frames).
/// \returns how many markers were filled.
std::size_t gap_fill(std::span<const Eigen::Vector3d> neutral, std::span<Eigen::Vector3d> positions,
                     std::span<const std::uint8_t> validity = {},
                     const GapFillOptions& options = {});

}  // namespace facerelay
