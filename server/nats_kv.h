#pragma once
// One JetStream key-value bucket (libnats's kvStore) behind RAII, for the cluster's
// shared state (cluster_registry.h) and leases (cluster_lease.h). Every call is a
// request to the NATS server and waits for its answer (at most the JetStream timeout
// given), so none may run on an io_context thread or a rig strand: the cluster's own
// thread (cluster_node.h) and the registry writer's call them.
//
// libnats's kvStore is thread-safe, and so is this object.
//
// A bucket has history 1 (only a key's newest value is kept) and, with a `ttl`, the
// stream's MaxAge: a value not written again within `ttl` disappears, which is how a
// lease or a heartbeat runs out (nats-server 2.9 has no per-key TTL).

#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "server/nats_connection.h"

struct __jsCtx;
struct __kvStore;
struct __kvWatcher;

namespace facerelay::server {

/// A key's value and the revision that wrote it.
struct KvEntry {
  std::string value;
  std::uint64_t revision = 0;
};

class NatsKvBucket {
 public:
  /// Opens bucket `name` on `connection` (which outlives this), creating it when absent
  /// with `ttl` (zero: values never age out). Each call waits at most `timeout`.
  /// \throw facerelay::IoError naming the bucket and libnats's reason (e.g. the server
  ///        runs without JetStream: start it with -js).
  NatsKvBucket(NatsConnection& connection, const std::string& name, std::chrono::milliseconds ttl,
               std::chrono::milliseconds timeout = std::chrono::milliseconds(1000));
  ~NatsKvBucket();
  NatsKvBucket(const NatsKvBucket&) = delete;
  NatsKvBucket& operator=(const NatsKvBucket&) = delete;

  const std::string& name() const { return name_; }

  /// The key's value, nothing when it has none (never written, deleted or aged out).
  /// \throw facerelay::IoError when the server does not answer.
  std::optional<KvEntry> get(const std::string& key);
  /// Writes `value` only when `key` has none. \return the new revision, nothing when the
  /// key has a value (or the server did not answer: `last_error()` says which).
  std::optional<std::uint64_t> create(const std::string& key, std::string_view value);
  /// Writes `value` only when the key's revision is still `last_revision`. \return the
  /// new revision, nothing when another write came between (or no answer).
  std::optional<std::uint64_t> update(const std::string& key, std::string_view value,
                                      std::uint64_t last_revision);
  /// Writes `value`. \throw facerelay::IoError when the server does not take it.
  std::uint64_t put(const std::string& key, std::string_view value);
  /// Deletes the key's value (a delete marker). \throw facerelay::IoError.
  void erase(const std::string& key);
  /// Every key with a value now. \throw facerelay::IoError.
  std::vector<std::string> keys();

  /// Why the last create or update wrote nothing. Thread-safe.
  std::string last_error() const;

 private:
  friend class NatsKvWatcher;
  struct Free {
    void operator()(__jsCtx* js) const;
    void operator()(__kvStore* kv) const;
  };
  std::string name_;
  std::unique_ptr<__jsCtx, Free> js_;
  std::unique_ptr<__kvStore, Free> kv_;
  mutable std::mutex error_mutex_;
  std::string last_error_;  // under error_mutex_
};

/// One change of a watched bucket.
struct KvUpdate {
  std::string key;
  std::string value;
  std::uint64_t revision = 0;
  bool is_delete = false;  ///< deleted or purged
};

/// Every key's value of a bucket, then each change as it is written (kvStore_WatchAll).
class NatsKvWatcher {
 public:
  /// \throw facerelay::IoError.
  explicit NatsKvWatcher(NatsKvBucket& bucket);
  ~NatsKvWatcher();
  NatsKvWatcher(const NatsKvWatcher&) = delete;
  NatsKvWatcher& operator=(const NatsKvWatcher&) = delete;
  /// The next change, waiting at most `timeout`; nothing when none came.
  std::optional<KvUpdate> next(std::chrono::milliseconds timeout);

 private:
  struct Free {
    void operator()(__kvWatcher* watcher) const;
  };
  std::unique_ptr<__kvWatcher, Free> watcher_;
};

/// Whether `key` may name a key of a bucket: [-/_=.a-zA-Z0-9]+, not starting or ending
/// with '.'.
bool is_valid_kv_key(std::string_view key);

}  // namespace facerelay::server
