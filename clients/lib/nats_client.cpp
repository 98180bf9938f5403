#include "clients/lib/nats_client.h"

#include <nats/nats.h>

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <utility>

#include "clients/lib/rig_lookup.h"
#include "proto/wire/nats_status.h"
#include "proto/wire/nats_subjects.h"

namespace facerelay::client {

namespace {

using Clock = std::chrono::steady_clock;

std::string reason(natsStatus status) { return wire::nats_status_text(status); }

struct FreeMessage {
  void operator()(natsMsg* message) const { natsMsg_Destroy(message); }
};
using Message = std::unique_ptr<natsMsg, FreeMessage>;

}  // namespace

/// The frames libnats delivered (on its threads), waiting for receive_frame.
struct NatsClient::Inbox {
  explicit Inbox(std::size_t capacity) : capacity(std::max<std::size_t>(capacity, 1)) {}
  const std::size_t capacity;
  std::mutex mutex;
  std::condition_variable arrived;
  std::deque<Message> messages;  // under mutex
  std::uint64_t dropped = 0;     // under mutex

  void push(natsMsg* raw) {
    Message message(raw);
    {
      std::lock_guard lock(mutex);
      if (messages.size() == capacity) {
        messages.pop_front();
        ++dropped;
      }
      messages.push_back(std::move(message));
    }
    arrived.notify_one();
  }
};

namespace {

// A subscription's callback gets a heap copy of the inbox's owner, deleted once libnats
// says the subscription delivers no more (its on-complete callback): a message that
// arrives while the client is destroyed finds the inbox alive.
void on_message(natsConnection*, natsSubscription*, natsMsg* message, void* closure) {
  (*static_cast<std::shared_ptr<NatsClient::Inbox>*>(closure))->push(message);
}

void on_complete(void* closure) {
  delete static_cast<std::shared_ptr<NatsClient::Inbox>*>(closure);
}

}  // namespace

struct NatsClient::Connection {
  natsConnection* connection = nullptr;
  std::vector<natsSubscription*> subscriptions;
  ~Connection() {
    for (natsSubscription* s : subscriptions) {
      natsSubscription_Unsubscribe(s);
      natsSubscription_Destroy(s);
    }
    if (connection != nullptr) {
      natsConnection_Close(connection);
      natsConnection_Destroy(connection);
    }
  }
};

NatsClient::NatsClient(NatsConnectOptions options)
    : options_(std::move(options)),
      connection_(std::make_unique<Connection>()),
      inbox_(std::make_shared<Inbox>(options_.max_pending_frames)) {
  natsOptions* o = nullptr;
  if (natsOptions_Create(&o) != NATS_OK) throw ConnectionError("NatsClient: no options object");
  natsStatus status = natsOptions_SetURL(o, options_.url.c_str());
  if (status == NATS_OK) status = natsOptions_SetName(o, options_.client_name.c_str());
  if (status == NATS_OK) status = natsOptions_SetTimeout(o, options_.timeout.count());
  if (status == NATS_OK) status = natsOptions_SetMaxReconnect(o, -1);
  if (status == NATS_OK) status = natsConnection_Connect(&connection_->connection, o);
  natsOptions_Destroy(o);
  if (status != NATS_OK) {
    connection_->connection = nullptr;
    throw ConnectionError("NatsClient: cannot connect to NATS at '" + options_.url +
                          "': " + reason(status));
  }
}

NatsClient::~NatsClient() = default;

v1::Reply NatsClient::call(v1::Request request) {
  const std::uint64_t id = ++next_request_id_;
  request.set_request_id(id);
  v1::Envelope envelope;
  *envelope.mutable_request() = std::move(request);
  const std::string bytes = envelope.SerializeAsString();
  natsMsg* raw = nullptr;
  const std::string subject(wire::kNatsControlSubject);
  const natsStatus status =
      natsConnection_Request(&raw, connection_->connection, subject.c_str(), bytes.data(),
                             static_cast<int>(bytes.size()), options_.timeout.count());
  const Message reply_message(raw);
  const std::string where =
      "NatsClient: request " + std::to_string(id) + " on " + subject + " of " + options_.url;
  if (status == NATS_TIMEOUT) {
    throw TimeoutError(where + ": no reply within " + std::to_string(options_.timeout.count()) +
                       " ms");
  }
  if (status == NATS_NO_RESPONDERS) {
    throw ConnectionError(where + ": no facerelayd serves the subject (started with --nats?)");
  }
  if (status != NATS_OK) throw ConnectionError(where + ": " + reason(status));
  v1::Envelope answer;
  const int length = natsMsg_GetDataLength(raw);
  if (!answer.ParseFromArray(natsMsg_GetData(raw), length) || !answer.has_reply() ||
      answer.reply().request_id() != id) {
    throw ProtocolError(where + ": the answer of " + std::to_string(length) +
                        " bytes is no Envelope{reply} of that request");
  }
  return std::move(*answer.mutable_reply());
}

v1::Reply NatsClient::request(v1::Request request) {
  const auto command = static_cast<int>(request.command_case());
  v1::Reply reply = call(std::move(request));
  if (reply.status() != v1::STATUS_CODE_OK) {
    throw RequestError("NatsClient::request: command " + std::to_string(command) + " failed on " +
                           options_.url + ": " + status_name(reply.status()) + ": " +
                           reply.message(),
                       reply.status(), reply.message());
  }
  return reply;
}

std::vector<v1::RigInfo> NatsClient::list_rigs() {
  v1::Request r;
  r.mutable_list_rigs();
  const v1::Reply reply = request(std::move(r));
  return {reply.list_rigs().rigs().begin(), reply.list_rigs().rigs().end()};
}

std::optional<v1::RigInfo> NatsClient::find_rig(const std::string& name_or_id) {
  return find_rig_in(list_rigs(), name_or_id);
}

v1::GetStatsResult NatsClient::stats() {
  v1::Request r;
  r.mutable_get_stats();
  return request(std::move(r)).get_stats();
}

std::string NatsClient::get_rig_file(std::uint32_t rig_id, std::uint64_t max_file_bytes) {
  // max_bytes 0: the daemon's largest piece that fits the server's max_payload.
  return fetch_rig_file(
      [this](v1::Request r) { return request(std::move(r)); }, rig_id, 0, max_file_bytes,
      "NatsClient::get_rig_file: rig " + std::to_string(rig_id) + " over " + options_.url);
}

void NatsClient::subscribe(const v1::RigInfo& rig, v1::VertexEncoding encoding) {
  if (encoding == v1::VERTEX_ENCODING_DELTA_INT16 && !rest_poses_.count(rig.rig_id())) {
    const std::string file = get_rig_file(rig.rig_id());
    const DriveApplier applier(std::as_bytes(std::span(file.data(), file.size())),
                               "rig " + std::to_string(rig.rig_id()) + " over " + options_.url);
    rest_poses_[rig.rig_id()] = applier.rig().rest;
  }
  const std::string subject = wire::nats_rig_frames_subject(rig.name(), encoding);
  auto* closure = new std::shared_ptr<Inbox>(inbox_);
  natsSubscription* subscription = nullptr;
  natsStatus status = natsConnection_Subscribe(&subscription, connection_->connection,
                                               subject.c_str(), on_message, closure);
  if (status != NATS_OK) {
    delete closure;
    throw ConnectionError("NatsClient: cannot subscribe to " + subject + ": " + reason(status));
  }
  connection_->subscriptions.push_back(subscription);
  status = natsSubscription_SetOnCompleteCB(subscription, on_complete, closure);
  if (status != NATS_OK) {
    throw ConnectionError("NatsClient: subscription to " + subject + ": " + reason(status));
  }
  // Unbounded in libnats but for its defaults: the inbox bounds what waits here.
  natsConnection_Flush(connection_->connection);  // the server knows the interest on return
}

bool NatsClient::receive_frame(ReceivedFrame& out, std::chrono::milliseconds timeout) {
  Message message;
  {
    std::unique_lock lock(inbox_->mutex);
    if (!inbox_->arrived.wait_for(lock, timeout, [&] { return !inbox_->messages.empty(); }))
      return false;
    message = std::move(inbox_->messages.front());
    inbox_->messages.pop_front();
  }
  const int length = natsMsg_GetDataLength(message.get());
  if (!envelope_.ParseFromArray(natsMsg_GetData(message.get()), length) ||
      !envelope_.has_vertex_frame()) {
    throw ProtocolError("NatsClient: a message of " + std::to_string(length) + " bytes on " +
                        natsMsg_GetSubject(message.get()) + " is no Envelope{vertex_frame}");
  }
  out.message.Swap(envelope_.mutable_vertex_frame());
  if (out.message.encoding() == v1::VERTEX_ENCODING_DRIVE) {
    out.positions.clear();
  } else {
    decode_vertices(out.message, rest_pose(out.message.rig_id()), out.positions);
  }
  out.decoded_time_ns = realtime_ns();
  return true;
}

std::span<const float> NatsClient::rest_pose(std::uint32_t rig_id) const {
  const auto it = rest_poses_.find(rig_id);
  if (it == rest_poses_.end()) return {};
  return it->second;
}

std::uint64_t NatsClient::frames_dropped() const {
  std::lock_guard lock(inbox_->mutex);
  return inbox_->dropped;
}

DriveApplier fetch_drive_applier(NatsClient& client, std::uint32_t rig_id) {
  const std::string bytes = client.get_rig_file(rig_id);
  return DriveApplier(std::as_bytes(std::span(bytes.data(), bytes.size())),
                      "rig " + std::to_string(rig_id) + " over " + client.options().url);
}

}  // namespace facerelay::client
