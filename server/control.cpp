#include "server/control.h"

#include <algorithm>
#include <exception>
#include <fstream>
#include <iterator>
#include <memory>
#include <mutex>
#include <optional>
#include <system_error>
#include <utility>
#include <vector>

#include <spdlog/spdlog.h>

#include "proto/wire/framing.h"
#include "proto/wire/length_unit.h"
#include "proto/wire/vertex_encoding.h"
#include "server/actor_store.h"
#include "server/registry_store.h"
#include "server/rig_file_access.h"
#include "server/rig_file_reply.h"
#include "server/rig_mesh_reply.h"
#include "server/session.h"

namespace facerelay::server {

namespace fs = std::filesystem;

namespace {

void set_status(v1::Reply& reply, v1::StatusCode status, std::string message) {
  reply.set_status(status);
  reply.set_message(std::move(message));
}

std::span<std::byte> as_writable_bytes(std::string& s) {
  return {reinterpret_cast<std::byte*>(s.data()), s.size()};
}

// The parts of one reply that finish on other threads (rigs calibrating on their strands,
// records written by the registry writer); the last part to finish sends the reply: OK
// with `success` when no part failed, else the first failure's status with every error.
class ReplyJoin {
 public:
  ReplyJoin(v1::Reply reply, std::string what, std::string success, Control::Done done)
      : reply_(std::move(reply)),
        what_(std::move(what)),
        success_(std::move(success)),
        done_(std::move(done)) {}

  // Announces a part; call before the part can finish.
  void add() { remaining_.fetch_add(1); }

  // Finishes a part; an empty error is success. Thread-safe.
  void finish(v1::StatusCode status, const std::string& error) {
    if (!error.empty()) {
      std::lock_guard lock(mutex_);
      if (errors_.empty()) status_ = status;
      errors_ += (errors_.empty() ? "" : "; ") + error;
    }
    if (remaining_.fetch_sub(1) != 1) return;
    std::lock_guard lock(mutex_);
    if (errors_.empty()) {
      set_status(reply_, v1::STATUS_CODE_OK, what_ + ": " + success_);
    } else {
      reply_.clear_result();
      set_status(reply_, status_, what_ + ": " + errors_);
    }
    done_(std::move(reply_));
  }

  // The setup's own part: starts at 1 so that no reply goes out before every part was added.
  void finish_setup() { finish(v1::STATUS_CODE_OK, {}); }

 private:
  v1::Reply reply_;
  std::string what_;
  std::string success_;
  Control::Done done_;
  std::atomic<std::size_t> remaining_{1};
  std::mutex mutex_;
  std::string errors_;
  v1::StatusCode status_ = v1::STATUS_CODE_OK;
};

/// A rig file's bytes for get_rig_file; null (logged) when it cannot be read.
std::shared_ptr<const std::string> read_rig_file_bytes(const fs::path& path,
                                                       const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in.is_open()) {
    spdlog::error("{}: its rig file cannot be opened again for get_rig_file", what);
    return nullptr;
  }
  auto bytes = std::make_shared<std::string>(std::istreambuf_iterator<char>(in),
                                             std::istreambuf_iterator<char>());
  if (in.bad()) {
    spdlog::error("{}: its rig file cannot be read back for get_rig_file", what);
    return nullptr;
  }
  return bytes;
}

std::string rig_label(const RigChannel& rig) {
  return "rig " + std::to_string(rig.id()) + " '" + rig.name() + "'";
}

}  // namespace

Control::Control(ControlContext context) : context_(std::move(context)) {}

void Control::handle(const std::shared_ptr<Session>& session, const v1::Request& request,
                     Done done) {
  v1::Reply reply;
  reply.set_request_id(request.request_id());
  switch (request.command_case()) {
    case v1::Request::kRegisterRig:
      return register_rig(request.register_rig(), std::move(reply), std::move(done));
    case v1::Request::kUnregisterRig:
      return unregister_rig(request.unregister_rig(), std::move(reply), std::move(done));
    case v1::Request::kListRigs:
      list_rigs(reply);
      break;
    case v1::Request::kBindSource:
      return bind_source(request.bind_source(), std::move(reply), std::move(done));
    case v1::Request::kSubscribe:
      subscribe(session, request.subscribe(), reply);
      break;
    case v1::Request::kUnsubscribe:
      unsubscribe(*session, request.unsubscribe(), reply);
      break;
    case v1::Request::kCalibrateActor:
      return calibrate_actor(request.calibrate_actor(), std::move(reply), std::move(done));
    case v1::Request::kGetRigMesh:
      rig_mesh_reply(context_.rigs, request.get_rig_mesh(), reply);
      break;
    case v1::Request::kGetRigFile:
      rig_file_reply(context_.rigs, request.get_rig_file(), reply);
      break;
    case v1::Request::kGetStats:
      *reply.mutable_get_stats() = context_.stats();
      set_status(reply, v1::STATUS_CODE_OK, "get_stats");
      break;
    default:
      set_status(reply, v1::STATUS_CODE_UNIMPLEMENTED,
                 "request " + std::to_string(request.request_id()) + ": unknown command " +
                     std::to_string(request.command_case()));
      break;
  }
  done(std::move(reply));
}

void Control::session_closed(const Session& session) {
  for (const auto& rig : context_.rigs.all()) rig->unsubscribe(&session);
  if (context_.markers) context_.markers->unsubscribe(&session);
}

state::v1::RigRecord Control::record_of(const RigChannel& rig) const {
  state::v1::RigRecord record;
  record.set_rig_id(rig.id());
  record.set_name(rig.name());
  record.set_rig_file(rig.rig_file());
  record.set_origin(rig.origin());
  record.set_source_id(rig.source_id());
  record.set_is_curve_driven(rig.is_curve_driven());
  return record;
}

// ---------------------------------------------------------------------------------------
// register_rig: resolve, then store, load and commit on the writer's thread

void Control::register_rig(const v1::RegisterRigRequest& request, v1::Reply reply, Done done) {
  const std::string what = "register_rig '" + request.name() + "'";
  const auto refuse = [&](v1::StatusCode status, std::string message) {
    set_status(reply, status, std::move(message));
    done(std::move(reply));
  };
  if (request.name().empty()) {
    return refuse(v1::STATUS_CODE_INVALID_ARGUMENT, "register_rig: empty rig name");
  }
  const bool is_upload = request.source_case() == v1::RegisterRigRequest::kUpload;
  if (!is_upload && request.source_case() != v1::RegisterRigRequest::kRigPath) {
    return refuse(v1::STATUS_CODE_INVALID_ARGUMENT, what + ": give a rig_path or an upload");
  }
  const std::string& uploaded = request.upload().rig_file();
  if (is_upload && uploaded.empty()) {
    return refuse(v1::STATUS_CODE_INVALID_ARGUMENT, what + ": the upload is empty");
  }
  if (is_upload && uploaded.size() > context_.max_upload_size) {
    return refuse(v1::STATUS_CODE_INVALID_ARGUMENT, what + ": the upload has " +
                                                        std::to_string(uploaded.size()) +
                                                        " bytes, more than max_upload_size " +
                                                        std::to_string(context_.max_upload_size));
  }
  if (!is_upload && context_.rig_directory.empty()) {
    context_.rig_context.bad_input.report(BadInput::kRigPathRefused,
                                          what + ": a rig_path, but no rig directory is set");
    return refuse(v1::STATUS_CODE_FAILED_PRECONDITION,
                  what +
                      ": this daemon reads no rig paths (it was started without "
                      "--rig-directory): upload the rig file instead");
  }
  if (const std::uint32_t other = context_.rigs.id_of(request.name()); other != 0) {
    return refuse(v1::STATUS_CODE_ALREADY_EXISTS, "register_rig: a rig named '" + request.name() +
                                                      "' exists (id " + std::to_string(other) +
                                                      ")");
  }
  // A failed registration's id is not reused; in a cluster the id comes from the cluster,
  // on the writer's thread (0 until then).
  const std::uint32_t id = context_.writer.cluster() ? 0 : context_.rigs.reserve_id();
  context_.writer.run(
      [this, id, request, reply = std::move(reply), done = std::move(done)]() mutable {
        load_and_commit(id, request, std::move(reply), done);
      });
}

void Control::load_and_commit(std::uint32_t id, const v1::RegisterRigRequest& request,
                              v1::Reply reply, const Done& done) {
  const std::string what = "register_rig '" + request.name() + "'";
  const bool is_upload = request.source_case() == v1::RegisterRigRequest::kUpload;
  const std::string& uploaded = request.upload().rig_file();
  const RegistryStore* store = context_.writer.rig_store();
  const auto refuse = [&](v1::StatusCode status, std::string message) {
    set_status(reply, status, std::move(message));
    done(std::move(reply));
  };
  ClusterState* const cluster = context_.writer.cluster();
  if (id == 0) {
    try {
      id = cluster->allocate_rig_id();
    } catch (const std::exception& e) {
      spdlog::error("{}: no rig id from the cluster: {}", what, e.what());
      return refuse(v1::STATUS_CODE_INTERNAL, what + ": no rig id from the cluster: " + e.what());
    }
  }
  // Error texts for the client: the daemon's folders named by role, not by path.
  const auto for_client = [this](std::string text) {
    text = redacted(std::move(text), context_.state_directory, "state directory");
    text = redacted(std::move(text), context_.staging_directory, "staging directory");
    return redacted(std::move(text), context_.rig_directory, "rig directory");
  };

  // Stage: the bytes in a 0600 file of a random name, never at a name a client could
  // predict, and never the final rigs/<id>.rig before they loaded.
  std::uint64_t size = uploaded.size();
  std::optional<StagedRigFile> staged;
  try {
    const fs::path folder =
        store ? store->rig_file_path(id).parent_path() : context_.staging_directory;
    if (is_upload) {
      staged.emplace(folder, std::to_string(id) + ".rig");
      staged->write(uploaded);
    } else {
      OpenedRigFile file = open_rig_file(context_.rig_directory, request.rig_path(),
                                         context_.max_rig_file_size, context_.rig_file_check);
      if (!file.is_open()) {
        context_.rig_context.bad_input.report(BadInput::kRigPathRefused,
                                              what + ": " + file.error());
        return refuse(
            file.is_not_found() ? v1::STATUS_CODE_NOT_FOUND : v1::STATUS_CODE_INVALID_ARGUMENT,
            what + ": " + file.error());
      }
      size = file.size();
      staged.emplace(folder, std::to_string(id) + ".rig");
      staged->copy_from(file.fd(), file.size());
    }
    staged->finish();
  } catch (const std::exception& e) {
    spdlog::error("{}: cannot stage the rig file: {}", what, e.what());
    return refuse(v1::STATUS_CODE_INTERNAL,
                  what + ": cannot stage the rig file: " + for_client(e.what()));
  }
  const std::string named = is_upload ? "the uploaded " + std::to_string(size) + "-byte rig file"
                                      : "the rig file '" + request.rig_path() + "'";

  // Load.
  std::unique_ptr<RemapStage> stage;
  try {
    stage = context_.factory(staged->path());
  } catch (const std::exception& e) {
    spdlog::warn("{}: {} does not load: {}", what, named, e.what());
    return refuse(v1::STATUS_CODE_INVALID_ARGUMENT,
                  what + ": " + named + " is not a valid rig: " + for_client(e.what()));
  }
  if (!stage) {
    return refuse(v1::STATUS_CODE_INTERNAL, what + ": the rig loader returned nothing");
  }

  // Commit: the checked file takes its name; without a state directory the stage keeps
  // what it loaded and the staged file goes.
  const fs::path rig_file =
      store ? store->rig_file_path(id) : fs::path(std::to_string(id) + ".rig");
  const auto discard = [&] {
    if (!store) return;
    try {
      store->remove(id);
    } catch (const std::exception& e) {
      spdlog::error("{}: {}", what, e.what());
    }
  };
  auto rig =
      std::make_shared<RigChannel>(context_.io, id, request.name(), rig_file.filename().string(),
                                   is_upload ? std::string("upload") : request.rig_path(),
                                   std::move(stage), context_.rig_context);
  rig->set_rig_file_bytes(read_rig_file_bytes(staged->path(), what));
  if (store) {
    try {
      staged->commit(rig_file);
      store->save(record_of(*rig));
    } catch (const std::exception& e) {
      spdlog::error("{}: cannot save the registry: {}", what, e.what());
      discard();
      return refuse(v1::STATUS_CODE_INTERNAL,
                    what + ": cannot save the registry: " + for_client(e.what()));
    }
    context_.writer.save_next_rig_id(id + 1);
  }
  staged.reset();
  if (cluster) {
    std::string error;
    const v1::StatusCode status = cluster->add_rig(*rig, record_of(*rig), error);
    if (status != v1::STATUS_CODE_OK) {
      discard();
      return refuse(status, what + ": " + error);
    }
  }
  if (const std::uint32_t other = context_.rigs.add(rig); other != 0) {  // registered meanwhile
    discard();
    return refuse(v1::STATUS_CODE_ALREADY_EXISTS, "register_rig: a rig named '" + request.name() +
                                                      "' exists (id " + std::to_string(other) +
                                                      ")");
  }
  spdlog::info("rig {} '{}': registered from {}, {} vertices in {}", id, request.name(), named,
               rig->vertex_count(), units_name(rig->units()));
  reply.mutable_register_rig()->set_rig_id(id);
  reply.mutable_register_rig()->set_vertex_count(static_cast<std::uint32_t>(rig->vertex_count()));
  reply.mutable_register_rig()->set_unit(wire::length_unit(rig->units()));
  set_status(reply, v1::STATUS_CODE_OK,
             what + ": rig " + std::to_string(id) + ", units " + units_name(rig->units()));
  done(std::move(reply));
}

// ---------------------------------------------------------------------------------------
// The other requests

void Control::unregister_rig(const v1::UnregisterRigRequest& request, v1::Reply reply, Done done) {
  const std::shared_ptr<RigChannel> rig = context_.rigs.remove(request.rig_id());
  if (!rig) {
    set_status(reply, v1::STATUS_CODE_NOT_FOUND,
               "unregister_rig: no rig " + std::to_string(request.rig_id()));
    return done(std::move(reply));
  }
  rig->unsubscribe_all();
  spdlog::info("{}: unregistered", rig_label(*rig));
  const std::uint32_t id = rig->id();
  context_.writer.remove_rig(id, [id, reply = std::move(reply),
                                  done = std::move(done)](const std::string& error) mutable {
    set_status(
        reply, v1::STATUS_CODE_OK,
        "unregister_rig: rig " + std::to_string(id) +
            (error.empty() ? "" : " (but its files stay in the state directory: " + error + ")"));
    done(std::move(reply));
  });
}

void Control::list_rigs(v1::Reply& reply) const {
  v1::ListRigsResult& result = *reply.mutable_list_rigs();
  const auto rigs = context_.rigs.all();
  for (const auto& rig : rigs) {
    v1::RigInfo& info = *result.add_rigs();
    info.set_rig_id(rig->id());
    info.set_name(rig->name());
    info.set_vertex_count(static_cast<std::uint32_t>(rig->vertex_count()));
    info.set_unit(wire::length_unit(rig->units()));
    info.set_source_id(rig->source_id());
    info.set_is_calibrated(rig->is_calibrated());
    info.set_drive(rig->is_curve_driven() ? v1::RIG_DRIVE_CURVES : v1::RIG_DRIVE_MARKERS);
    info.set_has_curve_drive(rig->has_curve_drive());
  }
  set_status(reply, v1::STATUS_CODE_OK, "list_rigs: " + std::to_string(rigs.size()) + " rig(s)");
}

void Control::bind_source(const v1::BindSourceRequest& request, v1::Reply reply, Done done) {
  const std::string what = "bind_source: source " + std::to_string(request.source_id());
  if (request.source_id() == 0) {
    set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT, "bind_source: source id 0 means 'none'");
    return done(std::move(reply));
  }
  std::vector<std::shared_ptr<RigChannel>> rigs;
  for (const std::uint32_t id : request.rig_ids()) {
    std::shared_ptr<RigChannel> rig = context_.rigs.find(id);
    if (!rig) {
      set_status(reply, v1::STATUS_CODE_NOT_FOUND, "bind_source: no rig " + std::to_string(id));
      return done(std::move(reply));
    }
    rigs.push_back(std::move(rig));
  }
  const bool is_curve_driven = request.drive() == v1::RIG_DRIVE_CURVES;
  if (is_curve_driven) {
    if (!context_.is_live_link_face_source ||
        !context_.is_live_link_face_source(request.source_id())) {
      set_status(reply, v1::STATUS_CODE_FAILED_PRECONDITION,
                 what +
                     " is not a Live Link Face source: only those carry the curves "
                     "RIG_DRIVE_CURVES needs");
      return done(std::move(reply));
    }
    for (const auto& rig : rigs) {
      if (rig->has_curve_drive()) continue;
      set_status(reply, v1::STATUS_CODE_FAILED_PRECONDITION,
                 "bind_source: " + rig_label(*rig) +
                     " has no curve drive (its rig file has no example shapes named like "
                     "ARKit's blendshapes: build it with facerelay-rig build --examples)");
      return done(std::move(reply));
    }
  } else if (request.drive() != v1::RIG_DRIVE_UNSPECIFIED &&
             request.drive() != v1::RIG_DRIVE_MARKERS) {
    set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
               "bind_source: unknown drive " + std::to_string(request.drive()));
    return done(std::move(reply));
  }
  const std::shared_ptr<const MarkerSample> neutral = context_.neutrals.find(request.source_id());
  const std::string success =
      "drives " + std::to_string(rigs.size()) + " rig(s), " +
      (is_curve_driven ? std::string("by its curves (no calibration needed)")
       : neutral       ? std::string("calibrated on its actor's neutral")
                       : std::string("not calibrated yet (its actor has no neutral: send "
                                           "calibrate_actor)"));
  auto join = std::make_shared<ReplyJoin>(std::move(reply), what, success, std::move(done));
  for (const auto& rig : rigs) {
    rig->bind(request.source_id());
    rig->set_curve_driven(is_curve_driven);
    if (neutral) {
      join->add();
      rig->post_calibrate(neutral, [join, label = rig_label(*rig)](const std::string& error) {
        join->finish(v1::STATUS_CODE_INVALID_ARGUMENT,
                     error.empty() ? error : label + " cannot calibrate on its neutral: " + error);
      });
    } else {
      rig->post_uncalibrate();
    }
    join->add();
    context_.writer.save_rig(record_of(*rig), [join](const std::string& error) {
      join->finish(v1::STATUS_CODE_INTERNAL,
                   error.empty() ? error : "bound, but not saved in the state directory: " + error);
    });
  }
  join->finish_setup();
}

void Control::subscribe(const std::shared_ptr<Session>& session,
                        const v1::SubscribeRequest& request, v1::Reply& reply) {
  v1::VertexEncoding encoding = request.encoding();
  if (encoding == v1::VERTEX_ENCODING_UNSPECIFIED) encoding = v1::VERTEX_ENCODING_FLOAT32;
  if (encoding != v1::VERTEX_ENCODING_FLOAT32 && encoding != v1::VERTEX_ENCODING_DELTA_INT16 &&
      encoding != v1::VERTEX_ENCODING_DRIVE) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                      "subscribe: unknown encoding " + std::to_string(request.encoding()));
  }
  if (request.rig_ids().empty() && request.marker_source_ids().empty()) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                      "subscribe: no rig ids and no marker source ids");
  }
  if (!request.marker_source_ids().empty() && !context_.markers) {
    return set_status(reply, v1::STATUS_CODE_UNIMPLEMENTED,
                      "subscribe: this daemon forwards no marker frames");
  }
  if (static_cast<std::size_t>(request.marker_source_ids_size()) > MarkerForwarder::kMaxSources) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                      "subscribe: " + std::to_string(request.marker_source_ids_size()) +
                          " marker source ids, more than " +
                          std::to_string(MarkerForwarder::kMaxSources));
  }
  if (request.frames_in_flight() > FrameCredits::kMaxFramesInFlight) {
    return set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                      "subscribe: frames_in_flight " + std::to_string(request.frames_in_flight()) +
                          ", more than " + std::to_string(FrameCredits::kMaxFramesInFlight));
  }
  std::vector<std::shared_ptr<RigChannel>> rigs;
  for (const std::uint32_t id : request.rig_ids()) {
    std::shared_ptr<RigChannel> rig = context_.rigs.find(id);
    if (!rig) {
      return set_status(reply, v1::STATUS_CODE_NOT_FOUND,
                        "subscribe: no rig " + std::to_string(id));
    }
    rigs.push_back(std::move(rig));
  }
  // The flow control first: the rigs' frames reach the session's strand after it.
  session->set_frames_in_flight({request.rig_ids().begin(), request.rig_ids().end()},
                                request.frames_in_flight());
  v1::SubscribeResult& result = *reply.mutable_subscribe();
  for (const auto& rig : rigs) {
    Subscription subscription;
    subscription.encoding = encoding;
    subscription.decimation = std::max<std::uint32_t>(request.decimation(), 1);
    rig->subscribe(session, subscription);
    if (encoding == v1::VERTEX_ENCODING_DELTA_INT16) {
      v1::RigRestPose& rest = *result.add_rest_poses();
      rest.set_rig_id(rig->id());
      rest.set_vertex_count(static_cast<std::uint32_t>(rig->vertex_count()));
      std::string& positions = *rest.mutable_positions();
      positions.resize(wire::float32_payload_size(rig->vertex_count()));
      wire::encode_float32(rig->rest_positions(), as_writable_bytes(positions));
    }
  }
  if (!request.marker_source_ids().empty()) {
    const std::vector<std::uint32_t> sources(request.marker_source_ids().begin(),
                                             request.marker_source_ids().end());
    context_.markers->subscribe(session, sources);
  }
  session->mark_subscriber();
  set_status(reply, v1::STATUS_CODE_OK,
             "subscribe: " + std::to_string(rigs.size()) + " rig(s) in " +
                 v1::VertexEncoding_Name(encoding) +
                 (request.frames_in_flight() == 0
                      ? std::string()
                      : ", at most " + std::to_string(request.frames_in_flight()) +
                            " frame(s) in flight") +
                 (request.marker_source_ids().empty()
                      ? std::string()
                      : ", the marker frames of " +
                            std::to_string(request.marker_source_ids_size()) + " source(s)"));
}

void Control::unsubscribe(const Session& session, const v1::UnsubscribeRequest& request,
                          v1::Reply& reply) {
  std::size_t count = 0;
  if (request.rig_ids().empty()) {
    session_closed(session);
    set_status(reply, v1::STATUS_CODE_OK, "unsubscribe: every rig");
    return;
  }
  for (const std::uint32_t id : request.rig_ids()) {
    if (const std::shared_ptr<RigChannel> rig = context_.rigs.find(id)) {
      rig->unsubscribe(&session);
      ++count;
    }
  }
  set_status(reply, v1::STATUS_CODE_OK, "unsubscribe: " + std::to_string(count) + " rig(s)");
}

void Control::calibrate_actor(const v1::CalibrateActorRequest& request, v1::Reply reply,
                              Done done) {
  const std::string what = "calibrate_actor: source " + std::to_string(request.source_id());
  std::shared_ptr<const MarkerSample> neutral;
  if (request.neutral_case() == v1::CalibrateActorRequest::kFrame) {
    v1::MarkerFrame frame = request.frame();
    frame.set_source_id(request.source_id());
    CheckedFrame checked = context_.ingest.check(frame);
    if (!checked.sample) {
      set_status(reply,
                 checked.reason == BadInput::kUndescribedSource
                     ? v1::STATUS_CODE_FAILED_PRECONDITION
                     : v1::STATUS_CODE_INVALID_ARGUMENT,
                 "calibrate_actor: the given frame cannot serve as the neutral: " + checked.error);
      return done(std::move(reply));
    }
    neutral = std::move(checked.sample);
  } else {
    std::string why;
    neutral = context_.ingest.newest(request.source_id(), why);
    if (!neutral) {
      set_status(reply, v1::STATUS_CODE_FAILED_PRECONDITION, what + ": " + why);
      return done(std::move(reply));
    }
  }
  reply.mutable_calibrate_actor()->set_source_sequence(
      request.neutral_case() == v1::CalibrateActorRequest::kFrame ? 0 : neutral->sequence);
  reply.mutable_calibrate_actor()->set_valid_marker_count(neutral->valid_count());

  const std::vector<std::shared_ptr<RigChannel>> rigs = context_.rigs.bound_to(request.source_id());
  // Every bound rig must take the neutral before it becomes the actor's: a frame no rig
  // can calibrate on is refused whole, and the earlier neutral stays.
  auto results = std::make_shared<std::vector<std::string>>(rigs.size());
  auto remaining = std::make_shared<std::atomic<std::size_t>>(rigs.size() + 1);
  auto finish = [this, what, neutral, rigs, results, remaining, reply = std::move(reply),
                 done = std::move(done)]() mutable {
    if (remaining->fetch_sub(1) != 1) return;
    std::string errors;
    for (std::size_t i = 0; i < rigs.size(); ++i) {
      if (!(*results)[i].empty()) {
        errors += (errors.empty() ? "" : "; ") + rig_label(*rigs[i]) + ": " + (*results)[i];
      }
    }
    if (!errors.empty()) {
      // Put back the earlier neutral on the rigs that took this one.
      const std::shared_ptr<const MarkerSample> earlier =
          context_.neutrals.find(neutral->description->source_id);
      for (std::size_t i = 0; i < rigs.size(); ++i) {
        if (!(*results)[i].empty()) continue;
        if (earlier) {
          rigs[i]->post_calibrate(earlier, {});
        } else {
          rigs[i]->post_uncalibrate();
        }
      }
      reply.clear_result();
      set_status(reply, v1::STATUS_CODE_INVALID_ARGUMENT,
                 what + ": not calibrated, the earlier neutral stays: " + errors);
      return done(std::move(reply));
    }
    context_.neutrals.set(neutral);
    // The marker filter's state belongs to the frames before the new neutral.
    context_.ingest.reset_filter(neutral->description->source_id);
    const std::string calibrated =
        what + ": calibrated (" + std::to_string(neutral->valid_count()) + " valid markers), " +
        (rigs.empty() ? std::string("no rig is bound yet; rigs bound later use this neutral")
                      : std::to_string(rigs.size()) + " bound rig(s)");
    context_.writer.save_actor(actor_record(*neutral), [calibrated, reply = std::move(reply),
                                                        done](const std::string& error) mutable {
      if (error.empty()) {
        set_status(reply, v1::STATUS_CODE_OK, calibrated);
      } else {
        set_status(reply, v1::STATUS_CODE_INTERNAL,
                   calibrated + ", but not saved in the state directory: " + error);
      }
      done(std::move(reply));
    });
  };
  auto shared_finish = std::make_shared<decltype(finish)>(std::move(finish));
  for (std::size_t i = 0; i < rigs.size(); ++i) {
    rigs[i]->post_calibrate(neutral, [i, results, shared_finish](const std::string& error) {
      (*results)[i] = error;
      (*shared_finish)();
    });
  }
  (*shared_finish)();
}

// ---------------------------------------------------------------------------------------
// Restore

void Control::restore() {
  const RegistryStore* store = context_.writer.rig_store();
  if (!store) return;
  if (context_.writer.cluster()) {
    spdlog::info(
        "state directory: not read in a cluster (--nats-node): the rigs and actors are the "
        "cluster's, in its key-value buckets");
    return;
  }
  StoredRegistry stored = store->load();
  context_.rigs.ensure_next_id(stored.next_rig_id);

  std::vector<std::string> skipped;
  for (const state::v1::ActorRecord& record : context_.writer.actor_store()->load(skipped)) {
    try {
      context_.neutrals.set(neutral_sample(record.neutral()));
      spdlog::info("state directory: the actor of source {} restored", record.source_id());
    } catch (const std::exception& e) {
      spdlog::error("state directory: the actor of source {}: skipped: {}", record.source_id(),
                    e.what());
    }
  }
  for (state::v1::RigRecord& record : stored.rigs) {
    const fs::path file = store->rig_file_path(record.rig_id()).parent_path() / record.rig_file();
    const std::string what =
        "state directory: rig " + std::to_string(record.rig_id()) + " '" + record.name() + "'";
    std::unique_ptr<RemapStage> stage;
    try {
      stage = context_.factory(file);
    } catch (const std::exception& e) {
      spdlog::error("{}: skipped, its rig file '{}' does not load: {}", what, file.string(),
                    e.what());
      continue;
    }
    if (!stage) {
      spdlog::error("{}: skipped, the rig loader returned nothing", what);
      continue;
    }
    auto rig =
        std::make_shared<RigChannel>(context_.io, record.rig_id(), record.name(), record.rig_file(),
                                     record.origin(), std::move(stage), context_.rig_context);
    rig->set_rig_file_bytes(read_rig_file_bytes(file, what));
    rig->bind(record.source_id());
    rig->set_curve_driven(record.is_curve_driven());
    // A record of a daemon from before calibrations belonged to the actor: its neutral
    // becomes the source's when the source has none (in the rig's unit, as it was used).
    if (record.has_calibration() && record.source_id() != 0 &&
        !context_.neutrals.find(record.source_id())) {
      try {
        const auto neutral = neutral_sample(record.calibration(), rig->units());
        context_.neutrals.set(neutral);
        context_.writer.save_actor(actor_record(*neutral));
      } catch (const std::exception& e) {
        spdlog::error("{}: its saved neutral does not apply: {}", what, e.what());
      }
    }
    if (const auto neutral = context_.neutrals.find(record.source_id())) {
      const std::string error = rig->calibrate(*neutral);  // the io_context does not run yet
      if (!error.empty()) {
        spdlog::error("{}: not calibrated, its actor's neutral does not apply: {}", what, error);
      }
    }
    spdlog::info("{}: restored, source {}", what, record.source_id());
    context_.rigs.add(std::move(rig));
  }
}

}  // namespace facerelay::server
