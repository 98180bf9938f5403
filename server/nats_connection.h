#pragma once
// The daemon's connection to a NATS server: libnats's C API (nats.h) behind RAII. One
// connection, thread-safe as libnats's is; publishes go into libnats's write buffer and
// may block on the socket when it is full, so the frame path never calls them directly
// (nats_publisher.h does, on its own thread). libnats reconnects for ever after a lost
// connection (every 500 ms); the disconnections, reconnections, closing and asynchronous
// errors (a slow consumer) are logged. The callbacks take no pointer to this object, so
// one libnats delivers late finds nothing freed.

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

struct __natsConnection;
struct __natsSubscription;
struct __natsMsg;

namespace facerelay::server {

/// One received message; owns it.
class NatsMessage {
 public:
  NatsMessage() = default;
  explicit NatsMessage(__natsMsg* message);
  std::string_view data() const;
  /// The subject it was published on.
  std::string_view subject() const;
  /// The subject to answer on, empty for none.
  std::string_view reply_subject() const;
  explicit operator bool() const { return message_ != nullptr; }

 private:
  struct Free {
    void operator()(__natsMsg* message) const;
  };
  std::unique_ptr<__natsMsg, Free> message_;
};

class NatsConnection {
 public:
  /// Connects to `url` (libnats's form; several comma-separated), naming the connection
  /// `client_name` on the server. The write buffer during a reconnection holds at most
  /// `reconnect_buffer_bytes`.
  /// \throw facerelay::IoError naming the URL and libnats's reason when no server answers.
  /// With `no_echo` the server does not deliver this connection's own publishes back to
  /// its subscriptions (a cluster node subscribes to the marker subjects it publishes on).
  NatsConnection(const std::string& url, const std::string& client_name,
                 std::size_t reconnect_buffer_bytes, bool no_echo = false);
  ~NatsConnection();
  NatsConnection(const NatsConnection&) = delete;
  NatsConnection& operator=(const NatsConnection&) = delete;

  /// Connected now (not reconnecting, not closed).
  bool is_connected() const;
  /// The server's largest message, bytes (its max_payload, 1 MiB by default).
  std::int64_t max_payload() const;
  /// Reconnections since the start.
  std::uint64_t reconnects() const;
  /// The URL connected to, for logs.
  std::string connected_url() const;

  /// Publishes `data` on `subject`. \return empty when libnats took it, else its reason.
  std::string publish(const std::string& subject, std::string_view data);

  /// A subscription whose messages are taken with `next`.
  class Subscription {
   public:
    /// The next message, waiting at most `timeout`; empty when none came.
    NatsMessage next(std::chrono::milliseconds timeout);
    /// Messages libnats dropped because `next` was not called fast enough.
    std::int64_t dropped() const;

   private:
    friend class NatsConnection;
    struct Free {
      void operator()(__natsSubscription* subscription) const;
    };
    std::unique_ptr<__natsSubscription, Free> subscription_;
  };

  /// Subscribes to `subject`; at most `max_pending_messages` wait in libnats. With a
  /// `queue_group`, each message goes to one member of the group only.
  /// \throw facerelay::IoError with libnats's reason.
  Subscription subscribe(const std::string& subject, int max_pending_messages,
                         const std::string& queue_group = {});

  /// libnats's connection, for JetStream (nats_kv.h) and asynchronous subscriptions
  /// (remote_source.h); owned by this.
  __natsConnection* native() const { return connection_.get(); }

 private:
  struct Close {
    void operator()(__natsConnection* connection) const;
  };
  std::unique_ptr<__natsConnection, Close> connection_;
};

}  // namespace facerelay::server
