#pragma once
// The sources a cluster node does not ingest itself (facerelayd --nats-node, README
// "Several nodes"): a source's frames reach one node, which publishes them on
// facerelay.v1.source.<id>.markers (nats_bus.h); a node that owns a rig bound to that
// source takes them from there into its own ingest, where they are checked like any
// input, and the rig runs as if the source were local.
//
// One subscription to facerelay.v1.source.*.markers and one thread: a message of a
// source in the wanted set (the sources of the rigs this node owns, set by the cluster's
// thread) is parsed and handed on, the others are skipped by their subject. The
// connection is made with no-echo, so the node's own publishes never come back; a frame
// of a source two nodes ingest arrives twice and the second copy is stale (counted by
// ingest). At most `max_pending_messages` wait in libnats: beyond, libnats drops them,
// counted as remote_source_dropped; a message that is no Envelope{stream_description}
// or Envelope{marker_frame} counts as malformed_envelope.
//
// Source ids are the cluster's: a source must come in at one node. A message of a source
// that also came in here within the last 2 s (`note_local`, from the daemon's ingest
// sink) means two nodes ingest one source id: it is dropped, counted as
// source_id_conflict (the local frames go on).

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string_view>
#include <thread>

#include "proto/facerelay.pb.h"
#include "server/bad_input.h"
#include "server/nats_connection.h"

namespace facerelay::server {

struct RemoteSourceSinks {
  /// Each called on the remote sources' thread; must not block for long.
  std::function<void(const v1::StreamDescription&)> description;
  std::function<void(const v1::MarkerFrame&)> frame;
};

class RemoteSources {
 public:
  /// Subscribes on `connection` (which outlives this) and starts the thread.
  /// \throw facerelay::IoError when the subscription fails.
  RemoteSources(NatsConnection& connection, RemoteSourceSinks sinks, BadInputCounters& bad_input,
                int max_pending_messages = 1024);
  ~RemoteSources();
  RemoteSources(const RemoteSources&) = delete;
  RemoteSources& operator=(const RemoteSources&) = delete;

  /// The sources whose frames are handed on from now on. Thread-safe.
  void set_wanted(std::set<std::uint32_t> source_ids);
  std::set<std::uint32_t> wanted() const;
  /// A frame of `source_id` came in at this node (not from NATS). Thread-safe, short.
  void note_local(std::uint32_t source_id);

  /// Messages handed on since the start.
  std::uint64_t messages() const { return messages_.load(std::memory_order_relaxed); }

 private:
  void run();
  void handle(const NatsMessage& message);

  RemoteSourceSinks sinks_;
  BadInputCounters& bad_input_;
  NatsConnection::Subscription subscription_;
  mutable std::mutex mutex_;
  std::set<std::uint32_t> wanted_;                                        // under mutex_
  std::map<std::uint32_t, std::chrono::steady_clock::time_point> local_;  // under mutex_
  std::atomic<std::uint64_t> messages_{0};
  std::int64_t dropped_seen_ = 0;  // on the thread
  std::atomic<bool> is_stopping_{false};
  std::thread thread_;  // last: started once the rest is built
};

/// The source id of "facerelay.v1.source.<id>.markers", nothing for another subject.
std::optional<std::uint32_t> markers_subject_source(std::string_view subject);

}  // namespace facerelay::server
