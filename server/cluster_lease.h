#pragma once
// Leases in a JetStream key-value bucket whose TTL is the lease (README "Several
// nodes"): a key held by one node, its value the node's name. One object per node and
// bucket; not thread-safe (ClusterNode guards it with a lock).
//
//   claim    kvStore_Create: succeeds only when the key has no value (never held, aged
//            out, or released); a released key (an empty value) is taken with an
//            update against its revision, so two nodes never both take it.
//   renew    kvStore_Update against the revision of our last write: succeeds only when
//            no one wrote the key since, and writes it again before the bucket's TTL
//            ages it out. A renewal that fails means the lease is lost (it ran out and
//            another node claimed it, or someone wrote it): the key is forgotten at once
//            and the caller drops what it held.
//   release  an empty value written against our revision: free for the next claim at
//            once, without waiting for the TTL, and never a value another node wrote.

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "server/nats_kv.h"

namespace facerelay::server {

class LeaseTable {
 public:
  /// Leases of `node` (a non-empty name) in `bucket`, which outlives this.
  LeaseTable(NatsKvBucket& bucket, std::string node);

  const std::string& node() const { return node_; }

  /// Takes `key` when no node holds it. \return true when it is ours now.
  bool claim(const std::string& key);
  /// Writes our lease of `key` again. \return false when it is not ours any more (then
  /// forgotten); false also for a key we did not hold.
  bool renew(const std::string& key);
  /// Gives `key` up (when ours). \return true when released, false when it was no longer
  /// ours (forgotten either way).
  bool release(const std::string& key);
  /// Forgets `key` without writing (the process gives up; the TTL frees it).
  void forget(const std::string& key) { held_.erase(key); }

  bool holds(const std::string& key) const { return held_.count(key) != 0; }
  /// The keys we hold, sorted.
  std::vector<std::string> held() const;
  /// The node that holds `key` now, nothing when it is free. \throw facerelay::IoError.
  std::optional<std::string> holder(const std::string& key);

 private:
  NatsKvBucket& bucket_;
  const std::string node_;
  std::map<std::string, std::uint64_t> held_;  // key -> revision of our last write
};

}  // namespace facerelay::server
