#include "proto/wire/fragmentation.h"

#include <algorithm>
#include <stdexcept>

namespace facerelay::wire {

namespace {

constexpr std::size_t kMaxSplitDatagramSize = 16384;
constexpr std::size_t kMaxSplitFragments = 65535;

}  // namespace

std::vector<std::string> split_datagram(std::string_view serialized, std::uint32_t source_id,
                                        std::uint32_t message_id, const SplitOptions& options) {
  if (serialized.empty()) {
    throw std::invalid_argument("split_datagram: empty message");
  }
  if (options.max_datagram_size <= kMaxFragmentOverhead ||
      options.max_datagram_size > kMaxSplitDatagramSize) {
    throw std::invalid_argument("split_datagram: max_datagram_size " +
                                std::to_string(options.max_datagram_size) + " outside (" +
                                std::to_string(kMaxFragmentOverhead) + ", " +
                                std::to_string(kMaxSplitDatagramSize) + "]");
  }
  if (serialized.size() <= options.max_datagram_size) {
    return {std::string(serialized)};
  }
  const std::size_t chunk = options.max_datagram_size - kMaxFragmentOverhead;
  const std::size_t count = (serialized.size() + chunk - 1) / chunk;
  if (count > kMaxSplitFragments) {
    throw std::invalid_argument("split_datagram: message of " + std::to_string(serialized.size()) +
                                " bytes needs " + std::to_string(count) + " fragments, more than " +
                                std::to_string(kMaxSplitFragments));
  }

  std::vector<std::string> datagrams(count);
  v1::Datagram datagram;
  v1::Fragment& fragment = *datagram.mutable_fragment();
  fragment.set_source_id(source_id);
  fragment.set_message_id(message_id);
  fragment.set_fragment_count(static_cast<std::uint32_t>(count));
  fragment.set_message_size(static_cast<std::uint32_t>(serialized.size()));
  for (std::size_t i = 0; i < count; ++i) {
    const std::size_t offset = i * chunk;
    fragment.set_fragment_index(static_cast<std::uint32_t>(i));
    fragment.set_offset(static_cast<std::uint32_t>(offset));
    fragment.mutable_payload()->assign(serialized.substr(offset, chunk));
    datagram.SerializeToString(&datagrams[i]);
  }
  return datagrams;
}

Reassembler::Reassembler(ReassemblerOptions options) : options_(options) {
  completed_.reserve(options_.completed_history);
}

std::size_t Reassembler::buffered_bytes() const {
  std::size_t bytes = 0;
  for (const Partial& partial : partials_) bytes += partial.data.size();
  return bytes;
}

void Reassembler::expire(std::chrono::nanoseconds now) {
  const auto is_expired = [&](const Partial& partial) {
    return now - partial.first_seen > options_.max_age;
  };
  const auto removed = std::remove_if(partials_.begin(), partials_.end(), is_expired);
  counters_.expired_incomplete += static_cast<std::uint64_t>(partials_.end() - removed);
  partials_.erase(removed, partials_.end());
}

void Reassembler::remember_completed(Key key) {
  if (options_.completed_history == 0) return;
  if (completed_.size() < options_.completed_history) {
    completed_.push_back(key);
  } else {
    completed_[completed_next_] = key;
    completed_next_ = (completed_next_ + 1) % options_.completed_history;
  }
}

bool Reassembler::was_completed(Key key) const {
  return std::find(completed_.begin(), completed_.end(), key) != completed_.end();
}

FragmentStatus Reassembler::add(const v1::Fragment& fragment, std::chrono::nanoseconds now,
                                std::string& message) {
  ++counters_.fragments;
  expire(now);

  const Key key{fragment.source_id(), fragment.message_id()};
  const std::uint32_t count = fragment.fragment_count();
  const std::uint32_t index = fragment.fragment_index();
  const std::size_t size = fragment.message_size();
  const std::size_t offset = fragment.offset();
  const std::size_t length = fragment.payload().size();
  auto partial = std::find_if(partials_.begin(), partials_.end(),
                              [&](const Partial& p) { return p.key == key; });

  const auto malformed = [&] {
    ++counters_.malformed;
    if (partial != partials_.end()) partials_.erase(partial);
    return FragmentStatus::kMalformed;
  };
  // Checks of the fragment by itself; `offset + length <= size` without overflow.
  if (count == 0 || count > options_.max_fragment_count || index >= count || size == 0 ||
      size > options_.max_message_size || length == 0 || offset > size || length > size - offset) {
    return malformed();
  }
  if (partial == partials_.end()) {
    if (was_completed(key)) {
      ++counters_.duplicate_fragments;
      return FragmentStatus::kDuplicate;
    }
    if (count == 1) {
      // A lone fragment must be the whole message.
      if (offset != 0 || length != size) return malformed();
      ++counters_.completed;
      remember_completed(key);
      message.assign(fragment.payload());
      return FragmentStatus::kCompleted;
    }
    if (partials_.size() >= options_.max_partial_messages) {
      if (options_.max_partial_messages == 0) {
        ++counters_.evicted_incomplete;
        return FragmentStatus::kIncomplete;
      }
      const auto oldest = std::min_element(
          partials_.begin(), partials_.end(),
          [](const Partial& a, const Partial& b) { return a.first_seen < b.first_seen; });
      partials_.erase(oldest);
      ++counters_.evicted_incomplete;
    }
    Partial fresh{key,
                  now,
                  count,
                  0,
                  std::vector<std::uint32_t>(count, 0),
                  std::vector<std::uint32_t>(count, 0),
                  std::string()};
    fresh.data.resize(size);
    partials_.push_back(std::move(fresh));
    partial = partials_.end() - 1;
  } else if (partial->fragment_count != count || partial->data.size() != size) {
    return malformed();
  }

  if (partial->lengths[index] != 0) {
    ++counters_.duplicate_fragments;
    return FragmentStatus::kDuplicate;
  }
  partial->offsets[index] = static_cast<std::uint32_t>(offset);
  partial->lengths[index] = static_cast<std::uint32_t>(length);
  ++partial->received_count;
  std::copy(fragment.payload().begin(), fragment.payload().end(),
            partial->data.begin() + static_cast<std::ptrdiff_t>(offset));
  if (partial->received_count < partial->fragment_count) return FragmentStatus::kIncomplete;
  // All fragments arrived: taken by index they must tile the message, without gap or
  // overlap.
  std::size_t end = 0;
  for (std::uint32_t i = 0; i < count; ++i) {
    if (partial->offsets[i] != end) return malformed();
    end += partial->lengths[i];
  }
  if (end != size) return malformed();

  message = std::move(partial->data);
  partials_.erase(partial);
  ++counters_.completed;
  remember_completed(key);
  return FragmentStatus::kCompleted;
}

}  // namespace facerelay::wire
