#include "proto/wire/sequence_tracker.h"

namespace facerelay::wire {

SequenceEvent SequenceTracker::observe(std::uint64_t sequence) {
  ++counters_.observed;
  if (!has_started_) {
    has_started_ = true;
    highest_ = sequence;
    run_start_ = sequence;
    seen_ = 1;
    ++counters_.in_order;
    return {SequenceClass::kFirst, 0};
  }

  const std::uint64_t distance = sequence > highest_ ? sequence - highest_ : highest_ - sequence;
  const bool is_restart_number =
      sequence < highest_ && distance > kWindow && sequence <= options_.restart_max_sequence;
  if (distance > options_.max_jump && !is_restart_number) {
    if (has_pending_jump_ && sequence == pending_jump_ + 1) {
      has_pending_jump_ = false;
      highest_ = sequence;
      run_start_ = sequence;
      seen_ = 1;
      ++counters_.restarts;
      return {SequenceClass::kRestart, 0};
    }
    has_pending_jump_ = true;
    pending_jump_ = sequence;
    ++counters_.jumps;
    return {SequenceClass::kJump, 0};
  }
  has_pending_jump_ = false;

  if (sequence > highest_) {
    const std::uint64_t step = sequence - highest_;
    seen_ = (step >= kWindow ? 0 : seen_ << step) | 1u;
    highest_ = sequence;
    if (step == 1) {
      ++counters_.in_order;
      return {SequenceClass::kInOrder, 0};
    }
    ++counters_.gaps;
    counters_.missing += step - 1;
    return {SequenceClass::kGap, step - 1};
  }

  const std::uint64_t age = highest_ - sequence;
  if (age > kWindow && sequence <= options_.restart_max_sequence) {
    highest_ = sequence;
    run_start_ = sequence;
    seen_ = 1;
    ++counters_.restarts;
    return {SequenceClass::kRestart, 0};
  }
  if (age < kWindow) {
    const std::uint64_t bit = std::uint64_t{1} << age;
    if (seen_ & bit) {
      ++counters_.duplicates;
      return {SequenceClass::kDuplicate, 0};
    }
    seen_ |= bit;
    // An unseen number above the run's first one was counted as missing by a gap.
    if (sequence > run_start_) --counters_.missing;
  }
  ++counters_.late;
  return {SequenceClass::kLate, 0};
}

}  // namespace facerelay::wire
