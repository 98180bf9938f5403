#pragma once
// Marker forwarding (SubscribeRequest.marker_source_ids, proto/facerelay.proto): the
// frames ingest accepted (after its checks: description, unit, counts, finiteness,
// plausibility, sequence), passed on to the connections that asked for their source. Each
// frame is encoded once, as an `Envelope` with `marker_frame` in the delimited wire
// format, and its bytes are shared by every subscriber; before a subscriber's first frame
// of a source, and whenever the source's description changes, the source's
// `StreamDescription` goes first (encoded once per description). The subscribers queue
// them in their bounded queue, one share per source (session.h).
//
// Hooked at ingest's sink (daemon.cpp), beside the hand-off to the rigs: `forward` is
// called under ingest's lock, in each source's arrival order, and never blocks. Its own
// lock is taken after ingest's. Thread-safe.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "proto/facerelay.pb.h"
#include "server/marker_sample.h"

namespace facerelay::server {

/// A receiver of forwarded marker frames.
class MarkerSubscriber {
 public:
  virtual ~MarkerSubscriber() = default;
  /// Queues `frame` (delimited Envelope bytes) of `source_id`, after `description` when
  /// it is not null. Thread-safe, must not block.
  virtual void deliver_markers(std::uint32_t source_id,
                               std::shared_ptr<const std::string> description,
                               std::shared_ptr<const std::string> frame) = 0;
};

/// The `StreamDescription` an accepted description came from.
v1::StreamDescription stream_description(const Description& description);

/// The `MarkerFrame` of an accepted sample: its description's revision, sequence, times,
/// and its markers as ingest left them (an implausible or non-finite one invalid).
v1::MarkerFrame marker_frame(const MarkerSample& sample);

class MarkerForwarder {
 public:
  /// Sources one subscription may ask for; more are refused (INVALID_ARGUMENT).
  static constexpr std::size_t kMaxSources = 64;

  /// Replaces the sources `subscriber` receives with `source_ids` (at most kMaxSources;
  /// duplicates count once). A source it already received keeps its description state.
  void subscribe(const std::shared_ptr<MarkerSubscriber>& subscriber,
                 const std::vector<std::uint32_t>& source_ids);
  /// Stops every source of `subscriber`.
  void unsubscribe(const MarkerSubscriber* subscriber);

  /// Passes `sample` on to its source's subscribers. Does not block.
  void forward(const std::shared_ptr<const MarkerSample>& sample);

  /// Subscriptions (subscriber, source) now.
  std::size_t subscription_count() const;

 private:
  struct Subscription {
    std::weak_ptr<MarkerSubscriber> subscriber;
    const MarkerSubscriber* identity = nullptr;
    std::uint32_t source_id = 0;
    std::shared_ptr<const Description> sent;  // the description it received last
  };
  struct Encoded {
    std::shared_ptr<const Description> description;
    std::shared_ptr<const std::string> bytes;
  };

  mutable std::mutex mutex_;
  std::vector<Subscription> subscriptions_;
  std::map<std::uint32_t, Encoded> descriptions_;  // per source, its newest, encoded
  std::atomic<std::size_t> count_{0};              // subscriptions_.size(), read unlocked
};

}  // namespace facerelay::server
