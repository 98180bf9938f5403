#pragma once
// Application-level fragmentation of UDP datagrams. A serialized `Datagram` that does
// not fit one datagram of `kMaxDatagramSize` bytes is cut into pieces, each wrapped in a
// `Fragment` inside a `Datagram` of its own; a `Reassembler` on the receiving side puts
// them back together, whatever their order, duplicates and losses.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "proto/facerelay.pb.h"

namespace facerelay::wire {

/// Largest UDP payload facerelay sends, bytes: below the 1,500-byte Ethernet MTU minus
/// IPv4/IPv6 and UDP headers, with room for tunnels, so no datagram is IP-fragmented.
inline constexpr std::size_t kMaxDatagramSize = 1400;

/// Upper bound of the bytes a fragment adds around its payload: the `Datagram` tag and
/// length (1 + 2), the `Fragment`'s six integer fields (6 × (1 tag + 5 varint)) and the
/// payload's tag and length (1 + 2). Payloads are shorter than 16,384 bytes, so their
/// lengths take two varint bytes at most.
inline constexpr std::size_t kMaxFragmentOverhead = 3 + 6 * 6 + 3;

/// Options of `split_datagram`.
struct SplitOptions {
  /// Largest datagram produced, bytes, envelope included. Default 1,400.
  /// \pre kMaxFragmentOverhead < max_datagram_size <= 16,384
  std::size_t max_datagram_size = kMaxDatagramSize;
};

/// The datagrams that carry `serialized` (a serialized `Datagram`) from source
/// `source_id`: `serialized` itself when it fits, otherwise
/// ceil(size / (max_datagram_size − kMaxFragmentOverhead)) serialized `Datagram`s, each
/// holding one `Fragment` with the given `message_id`, in order of `fragment_index`.
/// Every returned datagram is at most `options.max_datagram_size` bytes.
/// \throw std::invalid_argument when `serialized` is empty, when the options break their
///        precondition, or when the message needs more than 65,535 fragments.
std::vector<std::string> split_datagram(std::string_view serialized, std::uint32_t source_id,
                                        std::uint32_t message_id, const SplitOptions& options = {});

/// Options of a `Reassembler`; they bound its memory to
/// max_partial_messages × max_message_size bytes.
struct ReassemblerOptions {
  /// Largest reassembled message, bytes; a fragment announcing more is malformed.
  /// Default 1 MiB.
  std::size_t max_message_size = 1u << 20;
  /// Largest `fragment_count` accepted. Default 1,024.
  std::uint32_t max_fragment_count = 1024;
  /// Incomplete messages held at once; a new one beyond this evicts the oldest.
  /// Default 32.
  std::size_t max_partial_messages = 32;
  /// An incomplete message whose first fragment is older than this is dropped.
  /// Default 200 ms: a 120 Hz frame that late is useless.
  std::chrono::nanoseconds max_age = std::chrono::milliseconds(200);
  /// Messages remembered after completion, so that their late duplicates are counted as
  /// duplicates instead of starting a partial message that would expire. Default 64.
  std::size_t completed_history = 64;
};

/// What a `Reassembler` counted since it was made.
struct ReassemblerCounters {
  std::uint64_t fragments = 0;            ///< fragments passed to `add`
  std::uint64_t completed = 0;            ///< messages reassembled whole
  std::uint64_t duplicate_fragments = 0;  ///< fragments received twice (dropped)
  std::uint64_t expired_incomplete = 0;   ///< partial messages dropped for age
  std::uint64_t evicted_incomplete = 0;   ///< partial messages dropped for room
  std::uint64_t malformed = 0;            ///< fragments inconsistent in themselves or with
                                          ///< their siblings (dropped, with their message)
};

/// What `Reassembler::add` did with a fragment.
enum class FragmentStatus {
  kIncomplete,  ///< stored; its message still misses fragments
  kCompleted,   ///< it completed its message, now in `message`
  kDuplicate,   ///< its message already had it (or was already completed)
  kMalformed,   ///< inconsistent: dropped, and so is the partial message it belonged to
};

/// Reassembles fragmented datagrams keyed by (source_id, message_id).
///
/// Fragments may come in any order, twice, or never: a message completes when all its
/// `fragment_count` fragments arrived and, taken by index, tile its `message_size` bytes
/// (fragment 0 at offset 0, fragment i + 1 where fragment i ends, the last one ending at
/// `message_size`, as `split_datagram` makes them; anything else is malformed); an incomplete
/// message is dropped when it grows older than `max_age` or when room is needed for a
/// newer one. Time is passed in by the caller (`now`, any monotonic clock), so the class
/// is pure and its tests need no clock.
class Reassembler {
 public:
  explicit Reassembler(ReassemblerOptions options = {});

  /// Stores `fragment`, received at time `now`; first drops the partial messages older
  /// than `max_age` at `now`. On kCompleted, `message` holds the serialized `Datagram`
  /// (its earlier content replaced); otherwise `message` is left untouched.
  FragmentStatus add(const v1::Fragment& fragment, std::chrono::nanoseconds now,
                     std::string& message);

  /// Drops the partial messages older than `max_age` at `now`.
  void expire(std::chrono::nanoseconds now);

  /// Incomplete messages currently held.
  std::size_t partial_count() const { return partials_.size(); }

  /// Bytes currently allocated for incomplete messages.
  std::size_t buffered_bytes() const;

  const ReassemblerCounters& counters() const { return counters_; }

 private:
  struct Key {
    std::uint32_t source_id;
    std::uint32_t message_id;
    bool operator==(const Key&) const = default;
  };
  struct Partial {
    Key key;
    std::chrono::nanoseconds first_seen;
    std::uint32_t fragment_count;
    std::uint32_t received_count;
    // Per fragment index: its offset and payload length; length 0 while missing.
    std::vector<std::uint32_t> offsets;
    std::vector<std::uint32_t> lengths;
    std::string data;
  };

  void remember_completed(Key key);
  bool was_completed(Key key) const;

  ReassemblerOptions options_;
  ReassemblerCounters counters_;
  // At most max_partial_messages entries: a linear scan beats hashing at this size.
  std::vector<Partial> partials_;
  // Ring of the last completed_history completed keys.
  std::vector<Key> completed_;
  std::size_t completed_next_ = 0;
};

}  // namespace facerelay::wire
