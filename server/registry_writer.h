#pragma once
// The state directory's writes and the other blocking work of control requests (copying
// and loading rig files), off the frame path: one background thread runs them in the
// order they were asked for, so no io_context thread ever waits on a disk, and reports
// each outcome to its callback on that thread.
//
// Without a state directory nothing is written (the callbacks get no error), but the
// blocking work still runs on the background thread.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>

#include <boost/asio/thread_pool.hpp>

#include "proto/state.pb.h"
#include "server/actor_store.h"
#include "server/cluster_state.h"
#include "server/registry_store.h"

namespace facerelay::server {

class RegistryWriter {
 public:
  /// Called with an empty string on success, else the reason (already logged).
  using Done = std::function<void(const std::string& error)>;

  /// Opens the stores of `state_directory`; empty: persists nothing.
  /// \throw facerelay::IoError when the directory cannot be created.
  explicit RegistryWriter(const std::filesystem::path& state_directory);
  /// Waits for the queued work (see stop()).
  ~RegistryWriter();
  RegistryWriter(const RegistryWriter&) = delete;
  RegistryWriter& operator=(const RegistryWriter&) = delete;

  bool is_persistent() const { return rigs_.has_value(); }
  /// In a cluster (--nats-node): save_rig, remove_rig and save_actor also write to
  /// `cluster` (which outlives this), on this thread. Set before any write is queued.
  void set_cluster(ClusterState* cluster) { cluster_ = cluster; }
  ClusterState* cluster() const { return cluster_; }
  /// The stores, for reading them at start-up (before any write is queued); null
  /// without a state directory.
  const RegistryStore* rig_store() const { return rigs_ ? &*rigs_ : nullptr; }
  const ActorStore* actor_store() const { return actors_ ? &*actors_ : nullptr; }

  /// Saves a rig's record. A record of a rig removed before is not written again (ids
  /// are never reused), so a late save cannot bring an unregistered rig back.
  void save_rig(state::v1::RigRecord record, Done done = {});
  /// Removes a rig's record and rig file.
  void remove_rig(std::uint32_t rig_id, Done done = {});
  /// Saves the registry header when `next_rig_id` is higher than the one saved.
  void save_next_rig_id(std::uint32_t next_rig_id);
  /// Saves an actor's neutral.
  void save_actor(state::v1::ActorRecord record, Done done = {});

  /// Runs blocking `work` on the background thread, in order with the writes.
  void run(std::function<void()> work);

  /// Lets the queued work finish, then ends the thread; later calls run nothing.
  void stop();

 private:
  void write(const std::string& what, const std::function<void()>& action, const Done& done);

  std::optional<RegistryStore> rigs_;
  std::optional<ActorStore> actors_;
  ClusterState* cluster_ = nullptr;
  boost::asio::thread_pool thread_{1};
  // Only on thread_.
  std::set<std::uint32_t> removed_;
  std::uint32_t saved_next_rig_id_ = 0;
};

}  // namespace facerelay::server
