#pragma once
// Classification of the sequence numbers of a UDP stream, for ingest: what arrived in
// order, what was lost, what came twice or late, and when the source restarted.

#include <cstdint>

namespace facerelay::wire {

/// How a sequence number relates to the ones seen before it.
enum class SequenceClass {
  kFirst,      ///< the first number seen
  kInOrder,    ///< the highest so far plus one
  kGap,        ///< beyond the highest plus one: `SequenceEvent::missing` numbers skipped
  kDuplicate,  ///< seen already (within the last `SequenceTracker::kWindow` numbers)
  kLate,       ///< below the highest and not seen yet (or too old to tell)
  kRestart,    ///< back near zero after a high value, or a confirmed jump: a new run
  kJump,       ///< more than `SequenceTrackerOptions::max_jump` away from the highest:
               ///< dropped, the highest kept (a spoofed or corrupt number), unless the
               ///< next number follows it (then that one is a kRestart)
};

/// The classification of one sequence number.
struct SequenceEvent {
  SequenceClass kind = SequenceClass::kFirst;
  /// With kGap: how many numbers were skipped (the number minus the highest minus one).
  std::uint64_t missing = 0;

  /// True for a number newer than all before it (or a new run after a restart): the
  /// frame a live consumer applies. Late and duplicate frames are stale.
  bool is_newest() const {
    return kind == SequenceClass::kFirst || kind == SequenceClass::kInOrder ||
           kind == SequenceClass::kGap || kind == SequenceClass::kRestart;
  }
};

/// Options of a `SequenceTracker`.
struct SequenceTrackerOptions {
  /// A number at most this, arriving when the highest seen is more than `kWindow`
  /// above it, is a restart. Default 16: a source that restarts starts at 0 or 1, a few
  /// of its first frames may be lost.
  std::uint64_t restart_max_sequence = 16;
  /// A number more than this above or below the highest is a jump: dropped without
  /// moving the highest, so one spoofed datagram with sequence 2^63 cannot make every
  /// later real frame stale. When the number right after a jump continues it (jump + 1),
  /// the source really moved there: that number starts a new run (kRestart), so a
  /// genuine jump costs one frame. Default 65536 (18 minutes at 60 Hz).
  std::uint64_t max_jump = 65536;
};

/// What a `SequenceTracker` counted.
struct SequenceCounters {
  std::uint64_t observed = 0;    ///< numbers passed to `observe`
  std::uint64_t in_order = 0;    ///< kFirst and kInOrder
  std::uint64_t gaps = 0;        ///< kGap events
  std::uint64_t missing = 0;     ///< numbers skipped by gaps and not received late since
  std::uint64_t duplicates = 0;  ///< kDuplicate
  std::uint64_t late = 0;        ///< kLate
  std::uint64_t restarts = 0;    ///< kRestart
  std::uint64_t jumps = 0;       ///< kJump
};

/// Tracks one source's sequence numbers. Keeps the highest number seen and a bit per
/// each of the `kWindow` numbers below it, so duplicates and late arrivals are told
/// apart within that window; memory is constant.
///
/// A restart is recognised when a number at most `restart_max_sequence` follows a
/// highest more than `kWindow` above it; a source that restarts earlier than that has
/// its first numbers classed as duplicates or late until it passes its old highest.
/// A number further than `max_jump` from the highest is a kJump (see the options); two
/// numbers in a row that continue each other beyond it are a restart at the second.
class SequenceTracker {
 public:
  /// Numbers below the highest that are remembered as seen or not.
  static constexpr std::uint64_t kWindow = 64;

  explicit SequenceTracker(SequenceTrackerOptions options = {}) : options_(options) {}

  /// Classifies `sequence` and updates the state and the counters.
  SequenceEvent observe(std::uint64_t sequence);

  /// The highest number seen since the start or the last restart; 0 before any.
  std::uint64_t highest() const { return highest_; }

  bool has_started() const { return has_started_; }

  const SequenceCounters& counters() const { return counters_; }

 private:
  SequenceTrackerOptions options_;
  SequenceCounters counters_;
  bool has_started_ = false;
  std::uint64_t highest_ = 0;
  // The first number since the start or the last restart.
  std::uint64_t run_start_ = 0;
  // Bit k set: number highest_ − k was seen (bit 0 is highest_ itself).
  std::uint64_t seen_ = 0;
  // The last number classed kJump, while the next observation may confirm it.
  bool has_pending_jump_ = false;
  std::uint64_t pending_jump_ = 0;
};

}  // namespace facerelay::wire
