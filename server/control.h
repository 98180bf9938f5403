#pragma once
// The control requests of the protocol (proto/facerelay.proto, `Request`): register,
// unregister and list rigs, bind sources, calibrate actors, subscribe, stats. Each
// handler answers through `done`, exactly once, from whatever thread finished the work:
// at once for the quick ones, after the rigs' strands and the registry writer for those
// that calibrate or touch the state directory. Sessions run one request at a time, so a
// connection's replies keep its requests' order.
//
// register_rig in four steps: resolve (name, upload size, checked on the session's
// strand), stage (a rig_path opened inside the rig directory and checked by header and
// size, rig_file_access.h; the bytes written to a 0600 file of a random name in the
// state directory's rigs/ folder, or without one in the daemon's private staging
// folder) and load (the RemapStage compiled from the staged file) on the registry
// writer's thread, commit (the staged file renamed to rigs/<id>.rig, the record saved,
// the rig added, unless its name was taken meanwhile). Replies never quote a file's
// bytes nor the absolute path of the state, rig or staging directory; a rig_path outside
// the rig directory is answered like a missing one; refusals count as rig_path_refused.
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
#include "server/marker_forwarder.h"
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
  /// The state directory (for redacting error texts); empty when nothing persists.
  std::filesystem::path state_directory;
  /// The only folder rig paths are read from; empty: every rig_path is refused.
  std::filesystem::path rig_directory;
  /// Largest rig file read from the rig directory.
  std::uint64_t max_rig_file_size = 256u << 20;
  /// Largest upload.
  std::size_t max_upload_size = 64u << 20;
  /// The header check of the factory's rig files; empty: none.
  RigFileCheck rig_file_check;
  /// Where rig files are staged without a state directory: a private (0700) folder.
  std::filesystem::path staging_directory;
  /// The daemon's counters, for get_stats.
  std::function<v1::GetStatsResult()> stats;
  /// Where subscribe's marker_source_ids go; null: refused as unimplemented.
  MarkerForwarder* markers = nullptr;
  /// Whether a source id is a Live Link Face device's (whose frames carry curves); null:
  /// none is (the daemon has no Live Link Face port), RIG_DRIVE_CURVES is refused.
  std::function<bool(std::uint32_t source_id)> is_live_link_face_source;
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

  // In a cluster (--nats-node, cluster_node.h), on the cluster's thread:

  /// Builds rig `record` from its file's `bytes` (a rig this node now owns), bound and
  /// calibrated on its actor's neutral as before, its next frame sequence
  /// `last_sequence + 1`, and adds it. Null with `error` set when it does not load.
  std::shared_ptr<RigChannel> adopt_rig(const state::v1::RigRecord& record,
                                        std::shared_ptr<const std::string> bytes,
                                        std::uint64_t last_sequence, std::string& error);
  /// Removes rig `rig_id` (this node no longer owns it) and every subscription to it;
  /// the rig, or null.
  std::shared_ptr<RigChannel> drop_rig(std::uint32_t rig_id);
  /// An actor's neutral written by another node: kept, and every rig bound to its source
  /// recalibrated.
  void apply_actor(const state::v1::ActorRecord& record);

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
  void load_and_commit(std::uint32_t id, const v1::RegisterRigRequest& request, v1::Reply reply,
                       const Done& done);

  state::v1::RigRecord record_of(const RigChannel& rig) const;

  ControlContext context_;
};

}  // namespace facerelay::server
