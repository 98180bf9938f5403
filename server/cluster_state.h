#pragma once
// What the control requests tell the cluster (facerelayd --nats-node, cluster_node.h),
// without a dependency on NATS: a rig id from the cluster, the registered rig and its
// file, a binding, an unregistration and an actor's neutral written where every node
// reads them. Every call waits on the NATS server: only the registry writer's thread
// makes them (registry_writer.h, control.cpp).

#include <cstdint>
#include <string>

#include "proto/facerelay.pb.h"
#include "proto/state.pb.h"

namespace facerelay::server {

class RigChannel;

class ClusterState {
 public:
  virtual ~ClusterState() = default;
  /// A rig id no node of the cluster handed out. \throw std::exception.
  virtual std::uint32_t allocate_rig_id() = 0;
  /// Takes `rig`'s name, stores its record and file, and takes its lease for this node.
  /// \return STATUS_CODE_OK, or the status (ALREADY_EXISTS for a name taken on another
  ///         node, INTERNAL) with `error` set.
  virtual v1::StatusCode add_rig(const RigChannel& rig, const state::v1::RigRecord& record,
                                 std::string& error) = 0;
  /// A rig's record changed (bound to another source). \throw std::exception.
  virtual void save_rig(const state::v1::RigRecord& record) = 0;
  /// The rig is unregistered. \throw std::exception.
  virtual void remove_rig(std::uint32_t rig_id) = 0;
  /// An actor's neutral, for every node. \throw std::exception.
  virtual void save_actor(const state::v1::ActorRecord& record) = 0;
};

}  // namespace facerelay::server
