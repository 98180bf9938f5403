#include "server/nats_kv.h"

#include <nats/nats.h>

#include "core/errors.h"
#include "proto/wire/nats_status.h"

namespace facerelay::server {

namespace {

std::string reason(natsStatus status) { return wire::nats_status_text(status); }

struct FreeEntry {
  void operator()(kvEntry* entry) const { kvEntry_Destroy(entry); }
};

}  // namespace

void NatsKvBucket::Free::operator()(jsCtx* js) const { jsCtx_Destroy(js); }
void NatsKvBucket::Free::operator()(kvStore* kv) const { kvStore_Destroy(kv); }

bool is_valid_kv_key(std::string_view key) {
  if (key.empty() || key.front() == '.' || key.back() == '.') return false;
  for (const char c : key) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '-' || c == '/' || c == '_' || c == '=' || c == '.';
    if (!ok) return false;
  }
  return true;
}

NatsKvBucket::NatsKvBucket(NatsConnection& connection, const std::string& name,
                           std::chrono::milliseconds ttl, std::chrono::milliseconds timeout)
    : name_(name) {
  jsOptions options;
  jsOptions_Init(&options);
  options.Wait = timeout.count();
  jsCtx* js = nullptr;
  natsStatus status = natsConnection_JetStream(&js, connection.native(), &options);
  if (status != NATS_OK) throw IoError("NATS: no JetStream context: " + reason(status));
  js_.reset(js);
  kvConfig config;
  kvConfig_Init(&config);
  config.Bucket = name_.c_str();
  config.History = 1;
  config.TTL = std::chrono::duration_cast<std::chrono::nanoseconds>(ttl).count();
  kvStore* kv = nullptr;
  // Created when absent; a bucket of the same configuration is opened as it is.
  status = js_CreateKeyValue(&kv, js, &config);
  if (status != NATS_OK) {
    const std::string created = reason(status);
    status = js_KeyValue(&kv, js, name_.c_str());
    if (status != NATS_OK) {
      throw IoError("NATS: key-value bucket " + name_ + " cannot be created (" + created +
                    ") nor opened (" + reason(status) +
                    "); does the server run JetStream (nats-server -js)?");
    }
  }
  kv_.reset(kv);
}

NatsKvBucket::~NatsKvBucket() = default;

std::optional<KvEntry> NatsKvBucket::get(const std::string& key) {
  kvEntry* raw = nullptr;
  const natsStatus status = kvStore_Get(&raw, kv_.get(), key.c_str());
  if (status == NATS_NOT_FOUND) return std::nullopt;
  if (status != NATS_OK) throw IoError("NATS: " + name_ + " get " + key + ": " + reason(status));
  const std::unique_ptr<kvEntry, FreeEntry> entry(raw);
  const auto* data = static_cast<const char*>(kvEntry_Value(raw));
  const int length = kvEntry_ValueLen(raw);
  KvEntry out;
  if (data != nullptr && length > 0) out.value.assign(data, static_cast<std::size_t>(length));
  out.revision = kvEntry_Revision(raw);
  return out;
}

std::optional<std::uint64_t> NatsKvBucket::create(const std::string& key, std::string_view value) {
  std::uint64_t revision = 0;
  const natsStatus status = kvStore_Create(&revision, kv_.get(), key.c_str(), value.data(),
                                           static_cast<int>(value.size()));
  if (status == NATS_OK) return revision;
  std::lock_guard lock(error_mutex_);
  last_error_ = reason(status);
  return std::nullopt;
}

std::optional<std::uint64_t> NatsKvBucket::update(const std::string& key, std::string_view value,
                                                  std::uint64_t last_revision) {
  std::uint64_t revision = 0;
  const natsStatus status = kvStore_Update(&revision, kv_.get(), key.c_str(), value.data(),
                                           static_cast<int>(value.size()), last_revision);
  if (status == NATS_OK) return revision;
  std::lock_guard lock(error_mutex_);
  last_error_ = reason(status);
  return std::nullopt;
}

std::string NatsKvBucket::last_error() const {
  std::lock_guard lock(error_mutex_);
  return last_error_;
}

std::uint64_t NatsKvBucket::put(const std::string& key, std::string_view value) {
  std::uint64_t revision = 0;
  const natsStatus status =
      kvStore_Put(&revision, kv_.get(), key.c_str(), value.data(), static_cast<int>(value.size()));
  if (status != NATS_OK) throw IoError("NATS: " + name_ + " put " + key + ": " + reason(status));
  return revision;
}

void NatsKvBucket::erase(const std::string& key) {
  const natsStatus status = kvStore_Delete(kv_.get(), key.c_str());
  if (status != NATS_OK) throw IoError("NATS: " + name_ + " delete " + key + ": " + reason(status));
}

std::vector<std::string> NatsKvBucket::keys() {
  kvKeysList list{};
  const natsStatus status = kvStore_Keys(&list, kv_.get(), nullptr);
  std::vector<std::string> out;
  if (status == NATS_NOT_FOUND) return out;  // an empty bucket
  if (status != NATS_OK) throw IoError("NATS: " + name_ + " keys: " + reason(status));
  for (int i = 0; i < list.Count; ++i) out.emplace_back(list.Keys[i]);
  kvKeysList_Destroy(&list);
  return out;
}

void NatsKvWatcher::Free::operator()(kvWatcher* watcher) const {
  kvWatcher_Stop(watcher);
  kvWatcher_Destroy(watcher);
}

NatsKvWatcher::NatsKvWatcher(NatsKvBucket& bucket) {
  kvWatcher* raw = nullptr;
  const natsStatus status = kvStore_WatchAll(&raw, bucket.kv_.get(), nullptr);
  if (status != NATS_OK)
    throw IoError("NATS: cannot watch " + bucket.name() + ": " + reason(status));
  watcher_.reset(raw);
}

NatsKvWatcher::~NatsKvWatcher() = default;

std::optional<KvUpdate> NatsKvWatcher::next(std::chrono::milliseconds timeout) {
  for (;;) {
    kvEntry* raw = nullptr;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    if (kvWatcher_Next(&raw, watcher_.get(), timeout.count()) != NATS_OK) return std::nullopt;
    if (raw == nullptr) {  // the end of the initial values
      timeout = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (timeout.count() <= 0) return std::nullopt;
      continue;
    }
    const std::unique_ptr<kvEntry, FreeEntry> entry(raw);
    KvUpdate update;
    update.key = kvEntry_Key(raw);
    const auto* data = static_cast<const char*>(kvEntry_Value(raw));
    const int length = kvEntry_ValueLen(raw);
    if (data != nullptr && length > 0) update.value.assign(data, static_cast<std::size_t>(length));
    update.revision = kvEntry_Revision(raw);
    update.is_delete = kvEntry_Operation(raw) != kvOp_Put;
    return update;
  }
}

}  // namespace facerelay::server
