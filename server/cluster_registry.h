#pragma once
// The cluster's shared state (facerelayd --nats-node, README "Several nodes"): what every
// node must read to take a rig over, in JetStream key-value buckets rather than on one
// node's disk.
//
//   facerelay_rigs       rig.<id>         ClusterRig (state.proto): record, unit, size
//                        name.<hex name>  the rig id holding that name (unique names)
//                        next_rig_id      the next rig id, raised by compare-and-set
//                        sequence.<id>    ClusterRigSequence: the owner's newest sequence
//   facerelay_rig_files  <key>.manifest   ClusterRigFile; <key>.<i> the file's pieces
//   facerelay_actors     source.<id>      ActorRecord: the actor's neutral
//   facerelay_nodes      <node>           heartbeat (bucket TTL: the lease)
//   facerelay_leases     rig.<id>         the owner node's name (bucket TTL: the lease)
//
// nats.c 3.4 has no object store: a rig file is cut into pieces below the server's
// max_payload, under a content key (`sha256-` and the SHA-256 of its bytes, in hex: the
// same bytes are stored once; the CRC and the SHA-256 are checked when read back). Every call waits
// on the NATS server: the cluster's thread and the registry writer's thread call them, never the
// frame path.

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "proto/state.pb.h"
#include "server/nats_connection.h"
#include "server/nats_kv.h"

namespace facerelay::server {

class ClusterRegistry {
 public:
  /// Opens (creating) the buckets; `lease` is the TTL of the nodes' and leases' buckets.
  /// \throw facerelay::IoError when the server has no JetStream.
  ClusterRegistry(NatsConnection& connection, std::chrono::milliseconds lease);

  NatsKvBucket& nodes() { return nodes_; }
  NatsKvBucket& leases() { return leases_; }
  NatsKvBucket& actors() { return actors_; }

  /// A rig id no node handed out before (compare-and-set on next_rig_id).
  /// \throw facerelay::IoError when the server does not answer.
  std::uint32_t allocate_rig_id();
  /// Takes `name` for rig `rig_id`. \return 0 when taken now, else the id holding it.
  std::uint32_t claim_name(const std::string& name, std::uint32_t rig_id);
  void release_name(const std::string& name);

  /// Stores `bytes` (once per content) and returns its content key.
  std::string store_rig_file(const std::string& bytes);
  /// The file of content key `key`. \throw facerelay::IoError when a piece is missing
  /// or the CRC differs.
  std::shared_ptr<const std::string> load_rig_file(const std::string& key);

  void save_rig(const state::v1::ClusterRig& rig);
  std::optional<state::v1::ClusterRig> rig(std::uint32_t rig_id);
  /// The ids of every rig of the cluster, sorted.
  std::vector<std::uint32_t> rig_ids();
  /// Removes the rig's record, name and sequence (its file stays: another rig may share it).
  void remove_rig(std::uint32_t rig_id);

  void save_sequence(std::uint32_t rig_id, std::uint64_t sequence, bool is_final);
  std::optional<state::v1::ClusterRigSequence> sequence(std::uint32_t rig_id);

  void save_actor(const state::v1::ActorRecord& record);

  static std::string rig_key(std::uint32_t rig_id) { return "rig." + std::to_string(rig_id); }

 private:
  NatsConnection& connection_;
  NatsKvBucket rigs_;
  NatsKvBucket files_;
  NatsKvBucket actors_;
  NatsKvBucket nodes_;
  NatsKvBucket leases_;
};

}  // namespace facerelay::server
