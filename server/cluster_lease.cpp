#include "server/cluster_lease.h"

#include <stdexcept>
#include <utility>

#include "core/errors.h"

namespace facerelay::server {

LeaseTable::LeaseTable(NatsKvBucket& bucket, std::string node)
    : bucket_(bucket), node_(std::move(node)) {
  if (node_.empty()) throw std::invalid_argument("LeaseTable: an empty node name");
}

bool LeaseTable::claim(const std::string& key) {
  if (held_.count(key) != 0) return renew(key);
  if (const std::optional<std::uint64_t> revision = bucket_.create(key, node_)) {
    held_[key] = *revision;
    return true;
  }
  // Released (an empty value): taken against the revision that released it.
  std::optional<KvEntry> entry;
  try {
    entry = bucket_.get(key);
  } catch (const IoError&) {
    return false;
  }
  if (!entry || !entry->value.empty()) return false;
  if (const std::optional<std::uint64_t> revision = bucket_.update(key, node_, entry->revision)) {
    held_[key] = *revision;
    return true;
  }
  return false;
}

bool LeaseTable::renew(const std::string& key) {
  const auto it = held_.find(key);
  if (it == held_.end()) return false;
  if (const std::optional<std::uint64_t> revision = bucket_.update(key, node_, it->second)) {
    it->second = *revision;
    return true;
  }
  held_.erase(it);
  return false;
}

bool LeaseTable::release(const std::string& key) {
  const auto it = held_.find(key);
  if (it == held_.end()) return false;
  const bool is_released = bucket_.update(key, "", it->second).has_value();
  held_.erase(it);
  return is_released;
}

std::vector<std::string> LeaseTable::held() const {
  std::vector<std::string> keys;
  for (const auto& [key, revision] : held_) keys.push_back(key);
  return keys;
}

std::optional<std::string> LeaseTable::holder(const std::string& key) {
  const std::optional<KvEntry> entry = bucket_.get(key);
  if (!entry || entry->value.empty()) return std::nullopt;
  return entry->value;
}

}  // namespace facerelay::server
