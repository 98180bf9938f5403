#pragma once
// One node of a facerelayd cluster (--nats-node NAME, README "Several nodes"): the
// membership, the ownership of the rigs and the shared state, on a thread of its own
// (every call to NATS waits on the server; none runs on the io_context or a strand).
//
// Every third of the lease (--nats-lease-ms) the thread
//   1. writes the node's heartbeat (facerelay_nodes/<node>; the bucket's TTL is the
//      lease, so a dead node's heartbeat disappears),
//   2. renews each of its rigs' leases (cluster_lease.h) and drops at once a rig whose
//      renewal fails (another node owns it now),
//   3. records each owned rig's newest frame sequence (sequence.<id>),
//   4. balances: while it owns fewer than ceil(rigs / live nodes) it claims free rigs,
//      lowest id first, and adopts each (its file and record from the cluster, bound and
//      calibrated as before, with the same id and name); while it owns more, it releases
//      one per round (not one it took within two leases), recording its final sequence,
//   5. tells the remote sources (remote_source.h) which sources its rigs are bound to,
//   6. keeps the cluster's view for list_rigs on facerelay.v1.control.
// Between rounds it follows the actors' neutrals other nodes write (facerelay_actors),
// recalibrating its rigs bound to their sources.
//
// Sequences at a takeover: a rig released by its owner continues at its final sequence
// + 1 (no frame was produced after it). A rig whose owner died continues at the last
// recorded sequence + kTakeoverSequenceGap: more than its owner can have produced after
// its last record, so subscribers see a gap (the frames lost in the takeover), never a
// sequence twice and never a restart from 0.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "proto/facerelay.pb.h"
#include "server/cluster_lease.h"
#include "server/cluster_registry.h"
#include "server/cluster_state.h"
#include "server/metrics.h"
#include "server/nats_kv.h"
#include "server/remote_source.h"
#include "server/rig_channel.h"

namespace facerelay::server {

/// The sequence distance between the last one a dead owner recorded and the first its
/// successor produces (see above).
inline constexpr std::uint64_t kTakeoverSequenceGap = 65536;

struct ClusterNodeOptions {
  std::string node;
  std::chrono::milliseconds lease{1500};
};

/// What the node does to the daemon (Control's cluster part), from its thread.
struct ClusterHost {
  std::function<std::shared_ptr<RigChannel>(const state::v1::RigRecord&,
                                            std::shared_ptr<const std::string> rig_file,
                                            std::uint64_t last_sequence, std::string& error)>
      adopt;
  std::function<std::shared_ptr<RigChannel>(std::uint32_t rig_id)> drop;
  std::function<std::shared_ptr<RigChannel>(std::uint32_t rig_id)> find;
  std::function<void(const state::v1::ActorRecord&)> actor;
  /// Whether the actor of a source has a neutral here.
  std::function<bool(std::uint32_t source_id)> has_neutral;
};

class ClusterNode : public ClusterState {
 public:
  /// Opens the buckets (\throw facerelay::IoError without JetStream) and starts the
  /// thread. `remote` may be null (no rig is then fed from other nodes).
  ClusterNode(NatsConnection& connection, ClusterNodeOptions options, ClusterHost host,
              RemoteSources* remote);
  /// Stops the thread and releases every rig (final sequences recorded), so that the
  /// other nodes take them at their next round.
  ~ClusterNode() override;
  ClusterNode(const ClusterNode&) = delete;
  ClusterNode& operator=(const ClusterNode&) = delete;

  // ClusterState, on the registry writer's thread.
  std::uint32_t allocate_rig_id() override;
  v1::StatusCode add_rig(const RigChannel& rig, const state::v1::RigRecord& record,
                         std::string& error) override;
  void save_rig(const state::v1::RigRecord& record) override;
  void remove_rig(std::uint32_t rig_id) override;
  void save_actor(const state::v1::ActorRecord& record) override;

  /// list_rigs of the whole cluster, as of the last round: every rig, RigInfo.owner_node
  /// its owner (empty while none). Thread-safe.
  void list_rigs(v1::Reply& reply) const;

  /// facerelay_cluster_nodes_live, _rigs_owned, _rigs_total, _takeovers_total,
  /// _releases_total, _leases_lost_total.
  void add_metrics(MetricsText& metrics) const;

 private:
  void run();
  void round();
  void renew();
  void adopt(std::uint32_t rig_id);
  void release(std::uint32_t rig_id);
  void follow_actors(std::chrono::milliseconds wait);

  const ClusterNodeOptions options_;
  ClusterHost host_;
  RemoteSources* remote_;
  ClusterRegistry registry_;
  NatsKvWatcher actors_watcher_;

  std::mutex leases_mutex_;  // the lease table: the thread and the writer's thread
  LeaseTable leases_;
  std::map<std::uint32_t, std::chrono::steady_clock::time_point> claimed_at_;  // under it

  std::mutex actors_mutex_;
  std::map<std::string, std::string> written_actors_;  // key -> value this node wrote

  mutable std::mutex view_mutex_;
  std::vector<v1::RigInfo> view_;

  std::atomic<std::uint64_t> nodes_live_{0};
  std::atomic<std::uint64_t> rigs_total_{0};
  std::atomic<std::uint64_t> rigs_owned_{0};
  std::atomic<std::uint64_t> takeovers_{0};
  std::atomic<std::uint64_t> releases_{0};
  std::atomic<std::uint64_t> leases_lost_{0};

  std::chrono::steady_clock::time_point renewed_at_;
  std::mutex stop_mutex_;
  std::condition_variable stop_;
  bool is_stopping_ = false;  // under stop_mutex_
  std::thread thread_;        // last: started once the rest is built
};

}  // namespace facerelay::server
