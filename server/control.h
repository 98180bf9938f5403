#pragma once
// The control requests of the protocol (proto/facerelay.proto, `Request`): register,
// unregister and list rigs, bind sources, calibrate actors, subscribe, stats. Each
// handler answers through `done`, exactly once, from whatever thread finished the work:
// at once for the quick ones, after the rigs' strands and the registry writer for those
// that calibrate or touch the state directory. Sessions run one request at a time, so a
// connection's replies keep its requests' order.
//
// register_rig in four steps: resolve (name, path or upload, checked on the session's
// strand), store (the rig file copied into the state directory) and load (the
// RemapStage compiled) on the registry writer's thread, commit (the record saved, the
// rig added, unless its name was taken meanwhile).
//
// Calibration belongs to the actor: calibrate_actor keeps the source's neutral
// (ActorNeutrals, persisted), whether or not a rig is bound, and calibrates every rig
// bound to the source; bind_source calibrates a rig on its new source's neutral, or
// leaves it uncalibrated when that actor has none.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include <boost/asio/io_context.hpp>

#include "proto/facerelay.pb.h"
#include "server/actor_neutrals.h"
#include "server/ingest.h"
#include "server/registry_writer.h"
#include "server/remap_stage.h"
#include "server/rig_channel.h"
#include "server/rig_registry.h"

namespace facerelay::server {

class Session;

/// What Control works on; every reference outlives it.
struct ControlContext {
  boost::asio::io_context& io;
  RigRegistry& rigs;
  ActorNeutrals& neutrals;
  Ingest& ingest;
  RegistryWriter& writer;
  RemapStageFactory factory;
  RigChannelContext rig_context;
  /// Relative rig paths are resolved against it (the working directory when empty).
  std::filesystem::path state_directory;
  /// The daemon's counters, for get_stats.
  std::function<v1::GetStatsResult()> stats;
};

class Control {
 public:
  using Done = std::function<void(v1::Reply reply)>;

  explicit Control(ControlContext context);

  /// Serves `request` from `session`; `done` gets the reply (its request id set).
  void handle(const std::shared_ptr<Session>& session, const v1::Request& request, Done done);

  /// Removes every subscription of `session` (its connection closed).
  void session_closed(const Session& session);

  /// Reloads the registry and the actors' neutrals from the state directory (rigs that
  /// do not load are logged and skipped). Call once, before serving.
  void restore();

 private:
  void register_rig(const v1::RegisterRigRequest& request, v1::Reply reply, Done done);
  void unregister_rig(const v1::UnregisterRigRequest& request, v1::Reply reply, Done done);
  void list_rigs(v1::Reply& reply) const;
  void bind_source(const v1::BindSourceRequest& request, v1::Reply reply, Done done);
  void subscribe(const std::shared_ptr<Session>& session, const v1::SubscribeRequest& request,
                 v1::Reply& reply);
  void unsubscribe(const Session& session, const v1::UnsubscribeRequest& request, v1::Reply& reply);
  void calibrate_actor(const v1::CalibrateActorRequest& request, v1::Reply reply, Done done);

  // register_rig's store, load and commit steps, on the writer's thread.
  void load_and_commit(std::uint32_t id, const v1::RegisterRigRequest& request,
                       const std::filesystem::path& path, v1::Reply reply, const Done& done);

  state::v1::RigRecord record_of(const RigChannel& rig) const;

  ControlContext context_;
};

}  // namespace facerelay::server
