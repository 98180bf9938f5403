#pragma once
// facerelayd on NATS (`--nats URL`, README "NATS"): what the daemon publishes and serves
// there, on the subjects of proto/wire/nats_subjects.h.
//
// - Every accepted marker frame (after ingest's checks, as marker_forwarder.h forwards
//   it) is published once on facerelay.v1.source.<id>.markers as Envelope{marker_frame};
//   the source's Envelope{stream_description} goes first, again whenever it changes and
//   at least once a second, so a subscriber that joins late learns the marker names.
// - Every rig's frames are published in each of `encodings` on
//   facerelay.v1.rig.<name>.frames.<encoding>: the bytes the rig encoded once for its TCP
//   subscribers (the same buffer, past its varint prefix). The bus is one more subscriber
//   of each rig (one per encoding), added as the rig is registered.
// - facerelay.v1.control answers Envelope{request} with Envelope{reply}, the same
//   messages as TCP, for the requests that change nothing: list_rigs, get_stats,
//   get_rig_mesh, get_rig_file (whose pieces are cut to the server's max_payload). NATS
//   carries no control token, so the others are answered PERMISSION_DENIED (counted as
//   unauthorized); a reply over max_payload is RESOURCE_EXHAUSTED (reply_too_large).
//
// Nothing here stalls the frame path: publishes go through NatsPublisher's bounded
// queue and thread; control requests are served on a thread of their own.
//
// In a cluster (`node` set, --nats-node; cluster_node.h owns the rigs): the connection is
// made with no-echo (remote_source.h subscribes to the marker subjects this node
// publishes on), facerelay.v1.control is served in the queue group "facerelay" (one node
// answers each request; list_rigs from the cluster's view, `set_cluster_list_rigs`), and
// facerelay.v1.node.<node>.control answers as a single node does, on a thread of its own.
// The bus publishes the rigs this node has: the ones it owns.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "proto/facerelay.pb.h"
#include "server/bad_input.h"
#include "server/marker_sample.h"
#include "server/metrics.h"
#include "server/nats_connection.h"
#include "server/nats_publisher.h"
#include "server/rig_channel.h"

namespace facerelay::server {

class Control;

struct NatsBusOptions {
  std::string url;
  std::string client_name = "facerelayd";
  std::size_t max_pending_bytes = 16u << 20;
  std::vector<v1::VertexEncoding> encodings;
  /// The cluster node's name (--nats-node); empty: a single node.
  std::string node;
};

class NatsBus {
 public:
  /// Connects (\throw facerelay::IoError when no server answers) and starts serving the
  /// control subject with `control`, which outlives this.
  NatsBus(NatsBusOptions options, Control& control, BadInputCounters& bad_input);
  ~NatsBus();
  NatsBus(const NatsBus&) = delete;
  NatsBus& operator=(const NatsBus&) = delete;

  /// The connection (the cluster's buckets and remote sources use it too).
  NatsConnection& connection() { return connection_; }

  /// In a cluster: answers list_rigs on facerelay.v1.control with `list_rigs` (the
  /// cluster's view). Set before requests come (right after construction).
  void set_cluster_list_rigs(std::function<void(v1::Reply&)> list_rigs);

  /// Publishes `rig`'s frames from now on. Thread-safe.
  void add_rig(const std::shared_ptr<RigChannel>& rig);
  /// Publishes an accepted marker frame (and its description when due). Does not block.
  void publish_markers(const std::shared_ptr<const MarkerSample>& sample);

  /// Appends facerelay_nats_connected, _reconnects_total, _messages_published_total,
  /// _bytes_published_total, _pending_bytes and _control_requests_total.
  void add_metrics(MetricsText& metrics) const;

 private:
  class RigFrames;
  void serve_control(NatsConnection::Subscription& subscription, bool is_cluster_view);
  std::string answer(std::string_view request_bytes, bool is_cluster_view);

  const NatsBusOptions options_;
  Control& control_;
  BadInputCounters& bad_input_;
  NatsConnection connection_;
  NatsPublisher publisher_;
  std::atomic<std::uint64_t> control_requests_{0};

  std::mutex rigs_mutex_;
  std::map<std::uint32_t, std::vector<std::shared_ptr<RigFrames>>> rigs_;  // by rig id

  struct SourceState {
    std::shared_ptr<const std::string> subject;
    std::shared_ptr<const Description> description;  // the one last published
    std::chrono::steady_clock::time_point described_at;
  };
  std::mutex sources_mutex_;
  std::map<std::uint32_t, SourceState> sources_;

  std::mutex cluster_mutex_;
  std::function<void(v1::Reply&)> cluster_list_rigs_;  // under cluster_mutex_

  NatsConnection::Subscription control_subscription_;
  std::optional<NatsConnection::Subscription> node_subscription_;  // in a cluster
  std::atomic<bool> is_stopping_{false};
  std::thread control_thread_;  // last: started once the rest is built
  std::thread node_control_thread_;
};

}  // namespace facerelay::server
