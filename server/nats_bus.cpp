#include "server/nats_bus.h"

#include <algorithm>
#include <utility>

#include <spdlog/spdlog.h>

#include "proto/wire/framing.h"
#include "proto/wire/nats_subjects.h"
#include "server/control.h"
#include "server/marker_forwarder.h"

namespace facerelay::server {

namespace {

// A source's description is published again after this long, for late subscribers.
constexpr auto kDescriptionInterval = std::chrono::seconds(1);
// Sources remembered at most (their subjects and descriptions); beyond, forgotten.
constexpr std::size_t kMaxSources = 4096;
// Control requests waiting in libnats at most; more are dropped by libnats (logged).
constexpr int kMaxPendingRequests = 256;
// What a reply holds beside a rig file piece (ids, sizes, status, message).
constexpr std::int64_t kReplyOverheadBytes = 1024;
constexpr auto kControlPoll = std::chrono::milliseconds(100);

template <class Set>
std::shared_ptr<const std::string> serialized(Set set) {
  v1::Envelope envelope;
  set(envelope);
  auto bytes = std::make_shared<std::string>();
  envelope.SerializeToString(bytes.get());
  return bytes;
}

void set_status(v1::Reply& reply, v1::StatusCode status, std::string message) {
  reply.set_status(status);
  reply.set_message(std::move(message));
}

}  // namespace

/// One rig's frames in one encoding, published on the rig's subject of that encoding.
class NatsBus::RigFrames : public Subscriber {
 public:
  RigFrames(NatsPublisher& publisher, std::string subject, std::weak_ptr<RigChannel> rig)
      : publisher_(publisher),
        subject_(std::make_shared<const std::string>(std::move(subject))),
        rig(std::move(rig)) {}
  void deliver(std::uint32_t, std::shared_ptr<const std::string> frame) override {
    const std::string_view body = wire::delimited_body(*frame);
    publisher_.publish(subject_, std::move(frame), body);
  }

 private:
  NatsPublisher& publisher_;
  const std::shared_ptr<const std::string> subject_;

 public:
  const std::weak_ptr<RigChannel> rig;
};

NatsBus::NatsBus(NatsBusOptions options, Control& control, BadInputCounters& bad_input)
    : options_(std::move(options)),
      control_(control),
      bad_input_(bad_input),
      connection_(
          options_.url,
          options_.node.empty() ? options_.client_name : options_.client_name + " " + options_.node,
          options_.max_pending_bytes, !options_.node.empty()),
      publisher_(connection_, options_.max_pending_bytes, bad_input_),
      control_subscription_(connection_.subscribe(
          std::string(wire::kNatsControlSubject), kMaxPendingRequests,
          options_.node.empty() ? std::string() : std::string(wire::kNatsControlQueueGroup))),
      control_thread_([this] { serve_control(control_subscription_, !options_.node.empty()); }) {
  if (!options_.node.empty()) {
    node_subscription_.emplace(
        connection_.subscribe(wire::nats_node_control_subject(options_.node), kMaxPendingRequests));
    node_control_thread_ = std::thread([this] { serve_control(*node_subscription_, false); });
  }
  std::string encodings;
  for (const v1::VertexEncoding e : options_.encodings)
    encodings += (encodings.empty() ? "" : ",") + std::string(wire::nats_encoding_token(e));
  spdlog::info(
      "facerelayd: NATS: publishing markers on facerelay.v1.source.<id>.markers, rig frames "
      "({}) on facerelay.v1.rig.<name>.frames.<encoding>, serving {}",
      encodings.empty() ? "none" : encodings, wire::kNatsControlSubject);
}

NatsBus::~NatsBus() {
  is_stopping_.store(true);
  control_thread_.join();
  if (node_control_thread_.joinable()) node_control_thread_.join();
}

void NatsBus::set_cluster_list_rigs(std::function<void(v1::Reply&)> list_rigs) {
  std::lock_guard lock(cluster_mutex_);
  cluster_list_rigs_ = std::move(list_rigs);
}

void NatsBus::add_rig(const std::shared_ptr<RigChannel>& rig) {
  std::vector<std::shared_ptr<RigFrames>> publishers;
  for (const v1::VertexEncoding encoding : options_.encodings) {
    auto frames = std::make_shared<RigFrames>(
        publisher_, wire::nats_rig_frames_subject(rig->name(), encoding), rig);
    Subscription subscription;
    subscription.subscriber = frames;
    subscription.identity = frames.get();
    subscription.encoding = encoding;
    rig->subscribe(frames, subscription);
    publishers.push_back(std::move(frames));
  }
  std::lock_guard lock(rigs_mutex_);
  std::erase_if(rigs_, [](const auto& entry) {
    return entry.second.empty() || entry.second.front()->rig.expired();
  });
  rigs_[rig->id()] = std::move(publishers);
}

void NatsBus::publish_markers(const std::shared_ptr<const MarkerSample>& sample) {
  const std::uint32_t source_id = sample->description->source_id;
  std::shared_ptr<const std::string> subject;
  std::shared_ptr<const std::string> description;
  {
    std::lock_guard lock(sources_mutex_);
    if (sources_.size() >= kMaxSources && !sources_.count(source_id)) sources_.clear();
    SourceState& state = sources_[source_id];
    if (!state.subject) {
      state.subject = std::make_shared<const std::string>(wire::nats_markers_subject(source_id));
    }
    subject = state.subject;
    const auto now = std::chrono::steady_clock::now();
    if (state.description != sample->description ||
        now - state.described_at >= kDescriptionInterval) {
      state.description = sample->description;
      state.described_at = now;
      description = serialized([&](v1::Envelope& e) {
        *e.mutable_stream_description() = stream_description(*sample->description);
      });
    }
  }
  if (description) publisher_.publish(subject, description, *description);
  std::shared_ptr<const std::string> frame =
      serialized([&](v1::Envelope& e) { *e.mutable_marker_frame() = marker_frame(*sample); });
  publisher_.publish(std::move(subject), frame, *frame);
}

void NatsBus::serve_control(NatsConnection::Subscription& subscription, bool is_cluster_view) {
  while (!is_stopping_.load()) {
    const NatsMessage message = subscription.next(kControlPoll);
    if (!message) continue;
    control_requests_.fetch_add(1, std::memory_order_relaxed);
    if (message.reply_subject().empty()) {
      bad_input_.report(BadInput::kMalformedEnvelope,
                        "NATS: a message on " + std::string(wire::kNatsControlSubject) +
                            " without a reply subject (send it as a request)");
      continue;
    }
    const std::string reply = answer(message.data(), is_cluster_view);
    if (reply.empty()) continue;
    const std::string failure = connection_.publish(std::string(message.reply_subject()), reply);
    if (!failure.empty()) {
      bad_input_.report(BadInput::kNatsPublishFailed, "NATS: a control reply of " +
                                                          std::to_string(reply.size()) +
                                                          " bytes not published: " + failure);
    }
  }
}

std::string NatsBus::answer(std::string_view request_bytes, bool is_cluster_view) {
  v1::Envelope envelope;
  if (!envelope.ParseFromArray(request_bytes.data(), static_cast<int>(request_bytes.size())) ||
      !envelope.has_request()) {
    bad_input_.report(BadInput::kMalformedEnvelope, "NATS: a control message of " +
                                                        std::to_string(request_bytes.size()) +
                                                        " bytes that is no Envelope{request}");
    return {};
  }
  v1::Request request = std::move(*envelope.mutable_request());
  const std::int64_t max_payload = connection_.max_payload();
  v1::Envelope answered;
  v1::Reply& reply = *answered.mutable_reply();
  reply.set_request_id(request.request_id());
  switch (request.command_case()) {
    case v1::Request::kGetRigFile: {
      // One piece must fit one message.
      const auto room = static_cast<std::uint32_t>(
          std::clamp<std::int64_t>(max_payload - kReplyOverheadBytes, 1, 0xffffffff));
      v1::GetRigFileRequest& piece = *request.mutable_get_rig_file();
      if (piece.max_bytes() == 0 || piece.max_bytes() > room) piece.set_max_bytes(room);
      [[fallthrough]];
    }
    case v1::Request::kListRigs:
      if (is_cluster_view) {
        std::function<void(v1::Reply&)> list_rigs;
        {
          std::lock_guard lock(cluster_mutex_);
          list_rigs = cluster_list_rigs_;
        }
        if (list_rigs) {
          list_rigs(reply);
          break;
        }
      }
      [[fallthrough]];
    case v1::Request::kGetStats:
    case v1::Request::kGetRigMesh:
      control_.handle(nullptr, request, [&reply](v1::Reply r) { reply = std::move(r); });
      break;
    default:
      bad_input_.report(BadInput::kUnauthorized,
                        "NATS: control request " + std::to_string(request.request_id()) +
                            " (command " + std::to_string(request.command_case()) +
                            ") refused: NATS serves the requests that change nothing");
      set_status(reply, v1::STATUS_CODE_PERMISSION_DENIED,
                 "request " + std::to_string(request.request_id()) +
                     ": over NATS only list_rigs, get_stats, get_rig_mesh and get_rig_file are "
                     "served; send the others over TCP");
      break;
  }
  std::string bytes = answered.SerializeAsString();
  if (static_cast<std::int64_t>(bytes.size()) > max_payload) {
    const std::string what = "request " + std::to_string(request.request_id()) + ": the reply of " +
                             std::to_string(bytes.size()) +
                             " bytes is larger than the NATS server's max_payload of " +
                             std::to_string(max_payload) + " bytes";
    bad_input_.report(BadInput::kReplyTooLarge, "NATS: " + what);
    v1::Envelope refused;
    refused.mutable_reply()->set_request_id(request.request_id());
    set_status(*refused.mutable_reply(), v1::STATUS_CODE_RESOURCE_EXHAUSTED, what);
    bytes = refused.SerializeAsString();
  }
  return bytes;
}

void NatsBus::add_metrics(MetricsText& m) const {
  m.family("facerelay_nats_connected", "gauge", "1 while connected to the NATS server, else 0.");
  m.sample("facerelay_nats_connected", "", connection_.is_connected() ? 1.0 : 0.0);
  m.family("facerelay_nats_reconnects_total", "counter", "Reconnections to the NATS server.");
  m.sample("facerelay_nats_reconnects_total", "", static_cast<double>(connection_.reconnects()));
  m.family("facerelay_nats_messages_published_total", "counter",
           "Messages handed to libnats (marker frames, descriptions, rig frames).");
  m.sample("facerelay_nats_messages_published_total", "",
           static_cast<double>(publisher_.messages_published()));
  m.family("facerelay_nats_bytes_published_total", "counter", "Bytes of those messages.");
  m.sample("facerelay_nats_bytes_published_total", "",
           static_cast<double>(publisher_.bytes_published()));
  m.family("facerelay_nats_pending_bytes", "gauge",
           "Bytes waiting to be published (at most nats_max_pending_bytes).");
  m.sample("facerelay_nats_pending_bytes", "", static_cast<double>(publisher_.pending_bytes()));
  m.family("facerelay_nats_control_requests_total", "counter",
           "Messages received on facerelay.v1.control.");
  m.sample("facerelay_nats_control_requests_total", "",
           static_cast<double>(control_requests_.load(std::memory_order_relaxed)));
}

}  // namespace facerelay::server
