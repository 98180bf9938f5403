#include "server/marker_forwarder.h"

#include <algorithm>
#include <utility>

#include "proto/wire/framing.h"
#include "proto/wire/length_unit.h"
#include "proto/wire/marker_packing.h"

namespace facerelay::server {

namespace {

template <class Set>
std::shared_ptr<const std::string> delimited(Set set) {
  v1::Envelope envelope;
  set(envelope);
  auto bytes = std::make_shared<std::string>();
  wire::append_delimited(envelope, *bytes);
  return bytes;
}

}  // namespace

v1::StreamDescription stream_description(const Description& description) {
  v1::StreamDescription result;
  result.set_source_id(description.source_id);
  result.set_revision(description.revision);
  result.set_source_name(description.source_name);
  for (const std::string& name : description.marker_names) result.add_marker_names(name);
  result.set_unit(description.units ? wire::length_unit(*description.units)
                                    : v1::LENGTH_UNIT_UNSPECIFIED);
  result.set_frame_rate_hz(description.frame_rate_hz);
  return result;
}

v1::MarkerFrame marker_frame(const MarkerSample& sample) {
  v1::MarkerFrame frame;
  frame.set_source_id(sample.description->source_id);
  frame.set_description_revision(sample.description->revision);
  frame.set_sequence(sample.sequence);
  frame.set_capture_time_ns(sample.capture_time_ns);
  if (sample.timecode.ByteSizeLong() > 0) *frame.mutable_timecode() = sample.timecode;
  frame.set_source_time_s(sample.source_time_s);
  wire::pack_markers(sample.positions, sample.validity, frame);
  return frame;
}

void MarkerForwarder::subscribe(const std::shared_ptr<MarkerSubscriber>& subscriber,
                                const std::vector<std::uint32_t>& source_ids) {
  std::lock_guard lock(mutex_);
  std::vector<Subscription> kept;
  for (Subscription& s : subscriptions_) {
    if (s.identity != subscriber.get() && !s.subscriber.expired()) kept.push_back(std::move(s));
  }
  std::vector<Subscription> previous;
  for (Subscription& s : subscriptions_) {
    if (s.identity == subscriber.get()) previous.push_back(std::move(s));
  }
  for (const std::uint32_t id : source_ids) {
    const bool is_duplicate = std::any_of(kept.begin(), kept.end(), [&](const Subscription& s) {
      return s.identity == subscriber.get() && s.source_id == id;
    });
    if (is_duplicate) continue;
    Subscription added{subscriber, subscriber.get(), id, nullptr};
    for (const Subscription& p : previous) {
      if (p.source_id == id) added.sent = p.sent;
    }
    kept.push_back(std::move(added));
  }
  subscriptions_ = std::move(kept);
  count_.store(subscriptions_.size());
}

void MarkerForwarder::unsubscribe(const MarkerSubscriber* subscriber) {
  if (count_.load() == 0) return;
  std::lock_guard lock(mutex_);
  std::erase_if(subscriptions_, [subscriber](const Subscription& s) {
    return s.identity == subscriber || s.subscriber.expired();
  });
  count_.store(subscriptions_.size());
}

std::size_t MarkerForwarder::subscription_count() const { return count_.load(); }

void MarkerForwarder::forward(const std::shared_ptr<const MarkerSample>& sample) {
  if (count_.load(std::memory_order_relaxed) == 0) return;  // the common case: no one asked
  const std::uint32_t source_id = sample->description->source_id;
  std::vector<std::pair<std::shared_ptr<MarkerSubscriber>, std::shared_ptr<const std::string>>>
      receivers;
  std::shared_ptr<const std::string> frame;
  {
    std::lock_guard lock(mutex_);
    Encoded* encoded = nullptr;
    for (Subscription& s : subscriptions_) {
      if (s.source_id != source_id) continue;
      std::shared_ptr<MarkerSubscriber> subscriber = s.subscriber.lock();
      if (!subscriber) continue;
      std::shared_ptr<const std::string> description;
      if (s.sent != sample->description) {
        if (!encoded) {
          encoded = &descriptions_[source_id];
          if (encoded->description != sample->description) {
            encoded->description = sample->description;
            encoded->bytes = delimited([&](v1::Envelope& e) {
              *e.mutable_stream_description() = stream_description(*sample->description);
            });
          }
        }
        description = encoded->bytes;
        s.sent = sample->description;
      }
      receivers.emplace_back(std::move(subscriber), std::move(description));
    }
    if (receivers.empty()) return;
  }
  frame = delimited([&](v1::Envelope& e) { *e.mutable_marker_frame() = marker_frame(*sample); });
  for (auto& [subscriber, description] : receivers) {
    subscriber->deliver_markers(source_id, std::move(description), frame);
  }
}

}  // namespace facerelay::server
