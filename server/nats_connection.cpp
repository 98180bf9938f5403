#include "server/nats_connection.h"

#include <nats/nats.h>

#include <algorithm>
#include <array>

#include <spdlog/spdlog.h>

#include "core/errors.h"
#include "proto/wire/nats_status.h"

namespace facerelay::server {

namespace {

constexpr std::int64_t kReconnectWaitMs = 500;

// `url` without the user and password it may carry ("nats://user:pass@host" ->
// "nats://***@host"), for logs and errors; each comma-separated URL alike.
std::string redacted(const std::string& url) {
  std::string out;
  std::size_t start = 0;
  while (start <= url.size()) {
    const std::size_t comma = std::min(url.find(',', start), url.size());
    std::string one = url.substr(start, comma - start);
    const std::size_t scheme = one.find("://");
    const std::size_t from = scheme == std::string::npos ? 0 : scheme + 3;
    const std::size_t at = one.rfind('@');
    if (at != std::string::npos && at >= from) one.replace(from, at - from, "***");
    out += (out.empty() ? "" : ",") + one;
    start = comma + 1;
  }
  return out;
}

std::string url_of(natsConnection* connection) {
  std::array<char, 256> url{};
  if (natsConnection_GetConnectedUrl(connection, url.data(), url.size()) != NATS_OK) return "?";
  return url[0] == '\0' ? std::string("?") : redacted(url.data());
}

void on_disconnected(natsConnection* connection, void*) {
  if (natsConnection_IsClosed(connection)) return;  // closing: on_closed says so
  spdlog::warn(
      "facerelayd: NATS: disconnected from {}; reconnecting (frames are dropped, "
      "counted as nats_publish_failed, until then)",
      url_of(connection));
}

void on_reconnected(natsConnection* connection, void*) {
  spdlog::info("facerelayd: NATS: reconnected to {}", url_of(connection));
}

void on_closed(natsConnection*, void*) { spdlog::info("facerelayd: NATS: connection closed"); }

void on_error(natsConnection*, natsSubscription*, natsStatus status, void*) {
  spdlog::warn("facerelayd: NATS: {}", natsStatus_GetText(status));
}

std::string reason(natsStatus status) { return wire::nats_status_text(status); }

struct FreeOptions {
  void operator()(natsOptions* options) const { natsOptions_Destroy(options); }
};

}  // namespace

NatsMessage::NatsMessage(natsMsg* message) : message_(message) {}

void NatsMessage::Free::operator()(natsMsg* message) const { natsMsg_Destroy(message); }

std::string_view NatsMessage::data() const {
  if (!message_) return {};
  const int length = natsMsg_GetDataLength(message_.get());
  return length <= 0
             ? std::string_view()
             : std::string_view(natsMsg_GetData(message_.get()), static_cast<std::size_t>(length));
}

std::string_view NatsMessage::subject() const {
  const char* subject = message_ ? natsMsg_GetSubject(message_.get()) : nullptr;
  return subject == nullptr ? std::string_view() : std::string_view(subject);
}

std::string_view NatsMessage::reply_subject() const {
  const char* reply = message_ ? natsMsg_GetReply(message_.get()) : nullptr;
  return reply == nullptr ? std::string_view() : std::string_view(reply);
}

void NatsConnection::Close::operator()(natsConnection* connection) const {
  natsConnection_Close(connection);
  natsConnection_Destroy(connection);
}

void NatsConnection::Subscription::Free::operator()(natsSubscription* subscription) const {
  natsSubscription_Unsubscribe(subscription);
  natsSubscription_Destroy(subscription);
}

NatsConnection::NatsConnection(const std::string& url, const std::string& client_name,
                               std::size_t reconnect_buffer_bytes, bool no_echo) {
  natsOptions* raw = nullptr;
  if (natsOptions_Create(&raw) != NATS_OK) throw IoError("NATS: no options object");
  const std::unique_ptr<natsOptions, FreeOptions> options(raw);
  const int buffer = static_cast<int>(std::min<std::size_t>(
      std::max<std::size_t>(reconnect_buffer_bytes, 1), std::size_t{1} << 30));
  natsStatus status = natsOptions_SetURL(raw, url.c_str());
  if (status == NATS_OK) status = natsOptions_SetName(raw, client_name.c_str());
  if (status == NATS_OK) status = natsOptions_SetMaxReconnect(raw, -1);  // for ever
  if (status == NATS_OK) status = natsOptions_SetReconnectWait(raw, kReconnectWaitMs);
  if (status == NATS_OK) status = natsOptions_SetReconnectBufSize(raw, buffer);
  if (status == NATS_OK) status = natsOptions_SetDisconnectedCB(raw, on_disconnected, nullptr);
  if (status == NATS_OK) status = natsOptions_SetReconnectedCB(raw, on_reconnected, nullptr);
  if (status == NATS_OK) status = natsOptions_SetClosedCB(raw, on_closed, nullptr);
  if (status == NATS_OK) status = natsOptions_SetErrorHandler(raw, on_error, nullptr);
  if (status == NATS_OK && no_echo) status = natsOptions_SetNoEcho(raw, true);
  if (status != NATS_OK) {
    throw IoError("NATS URL '" + redacted(url) + "' cannot be used: " + reason(status));
  }
  natsConnection* connection = nullptr;
  status = natsConnection_Connect(&connection, raw);
  if (status != NATS_OK) {
    throw IoError("cannot connect to NATS at '" + redacted(url) + "': " + reason(status));
  }
  connection_.reset(connection);
  spdlog::info("facerelayd: NATS: connected to {} (max_payload {} bytes)", connected_url(),
               max_payload());
}

NatsConnection::~NatsConnection() = default;

bool NatsConnection::is_connected() const {
  return natsConnection_Status(connection_.get()) == NATS_CONN_STATUS_CONNECTED;
}

std::int64_t NatsConnection::max_payload() const {
  return natsConnection_GetMaxPayload(connection_.get());
}

std::uint64_t NatsConnection::reconnects() const {
  natsStatistics* stats = nullptr;
  if (natsStatistics_Create(&stats) != NATS_OK) return 0;
  std::uint64_t in_messages = 0, in_bytes = 0, out_messages = 0, out_bytes = 0, reconnects = 0;
  if (natsConnection_GetStats(connection_.get(), stats) == NATS_OK)
    natsStatistics_GetCounts(stats, &in_messages, &in_bytes, &out_messages, &out_bytes,
                             &reconnects);
  natsStatistics_Destroy(stats);
  return reconnects;
}

std::string NatsConnection::connected_url() const { return url_of(connection_.get()); }

std::string NatsConnection::publish(const std::string& subject, std::string_view data) {
  const natsStatus status = natsConnection_Publish(connection_.get(), subject.c_str(), data.data(),
                                                   static_cast<int>(data.size()));
  return status == NATS_OK ? std::string() : reason(status);
}

NatsConnection::Subscription NatsConnection::subscribe(const std::string& subject,
                                                       int max_pending_messages,
                                                       const std::string& queue_group) {
  natsSubscription* raw = nullptr;
  natsStatus status = queue_group.empty()
                          ? natsConnection_SubscribeSync(&raw, connection_.get(), subject.c_str())
                          : natsConnection_QueueSubscribeSync(&raw, connection_.get(),
                                                              subject.c_str(), queue_group.c_str());
  if (status != NATS_OK) {
    throw IoError("NATS: cannot subscribe to " + subject + ": " + reason(status));
  }
  Subscription subscription;
  subscription.subscription_.reset(raw);
  // Bytes: libnats's default (64 MiB), messages: the caller's.
  natsSubscription_SetPendingLimits(raw, max_pending_messages, 64 << 20);
  return subscription;
}

NatsMessage NatsConnection::Subscription::next(std::chrono::milliseconds timeout) {
  natsMsg* message = nullptr;
  if (natsSubscription_NextMsg(&message, subscription_.get(), timeout.count()) != NATS_OK)
    return NatsMessage();
  return NatsMessage(message);
}

std::int64_t NatsConnection::Subscription::dropped() const {
  std::int64_t messages = 0;
  natsSubscription_GetDropped(subscription_.get(), &messages);
  return messages;
}

}  // namespace facerelay::server
