#include "server/cluster_registry.h"

#include <algorithm>
#include <span>

#include "core/crc32.h"
#include "core/errors.h"
#include "server/shared_rigs.h"

namespace facerelay::server {

namespace {

// Room a piece leaves in a message for JetStream's headers and the subject.
constexpr std::int64_t kPieceOverheadBytes = 4096;
constexpr int kMaxCompareAndSetTries = 64;

std::uint32_t crc_of(const std::string& bytes) {
  return crc32(std::as_bytes(std::span(bytes.data(), bytes.size())));
}

std::string hex(std::string_view bytes) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string out;
  for (const char c : bytes) {
    out += kDigits[static_cast<unsigned char>(c) >> 4];
    out += kDigits[static_cast<unsigned char>(c) & 15];
  }
  return out;
}

std::string name_key(const std::string& name) { return "name." + hex(name); }

/// A rig file's key in facerelay_rig_files: the SHA-256 of its bytes, so that no client
/// can make two files share one (as with a checksum) and get another's rig.
std::string content_key(const std::string& bytes) {
  const SharedRigs::Digest digest = sha256(bytes);
  return "sha256-" +
         hex(std::string_view(reinterpret_cast<const char*>(digest.data()), digest.size()));
}
std::string sequence_key(std::uint32_t rig_id) { return "sequence." + std::to_string(rig_id); }

template <class Message>
Message parsed(const KvEntry& entry, const std::string& what) {
  Message message;
  if (!message.ParseFromString(entry.value)) throw IoError("NATS: " + what + " does not parse");
  return message;
}

}  // namespace

ClusterRegistry::ClusterRegistry(NatsConnection& connection, std::chrono::milliseconds lease)
    : connection_(connection),
      rigs_(connection, "facerelay_rigs", std::chrono::milliseconds(0)),
      files_(connection, "facerelay_rig_files", std::chrono::milliseconds(0)),
      actors_(connection, "facerelay_actors", std::chrono::milliseconds(0)),
      nodes_(connection, "facerelay_nodes", lease),
      leases_(connection, "facerelay_leases", lease) {}

std::uint32_t ClusterRegistry::allocate_rig_id() {
  for (int attempt = 0; attempt < kMaxCompareAndSetTries; ++attempt) {
    const std::optional<KvEntry> entry = rigs_.get("next_rig_id");
    std::uint32_t next = 1;
    if (entry) next = static_cast<std::uint32_t>(std::stoul(entry->value));
    const std::string after = std::to_string(next + 1);
    const std::optional<std::uint64_t> written =
        entry ? rigs_.update("next_rig_id", after, entry->revision)
              : rigs_.create("next_rig_id", after);
    if (written) return next;
  }
  throw IoError("NATS: no rig id after " + std::to_string(kMaxCompareAndSetTries) + " tries (" +
                rigs_.last_error() + ")");
}

std::uint32_t ClusterRegistry::claim_name(const std::string& name, std::uint32_t rig_id) {
  if (rigs_.create(name_key(name), std::to_string(rig_id))) return 0;
  const std::optional<KvEntry> holder = rigs_.get(name_key(name));
  if (!holder) throw IoError("NATS: rig name '" + name + "' not taken: " + rigs_.last_error());
  return static_cast<std::uint32_t>(std::stoul(holder->value));
}

void ClusterRegistry::release_name(const std::string& name) { rigs_.erase(name_key(name)); }

std::string ClusterRegistry::store_rig_file(const std::string& bytes) {
  const std::uint32_t crc = crc_of(bytes);
  const std::string key = content_key(bytes);
  if (files_.get(key + ".manifest")) return key;  // stored before
  const std::size_t piece = static_cast<std::size_t>(
      std::max<std::int64_t>(connection_.max_payload() - kPieceOverheadBytes, 1024));
  state::v1::ClusterRigFile manifest;
  manifest.set_size_bytes(bytes.size());
  manifest.set_crc32(crc);
  std::uint32_t count = 0;
  for (std::size_t at = 0; at < bytes.size(); at += piece, ++count) {
    files_.put(key + "." + std::to_string(count),
               std::string_view(bytes).substr(at, std::min(piece, bytes.size() - at)));
  }
  manifest.set_piece_count(count);
  files_.put(key + ".manifest", manifest.SerializeAsString());  // last: the file is whole
  return key;
}

std::shared_ptr<const std::string> ClusterRegistry::load_rig_file(const std::string& key) {
  const std::optional<KvEntry> entry = files_.get(key + ".manifest");
  if (!entry) throw IoError("NATS: no rig file " + key + " in facerelay_rig_files");
  const auto manifest = parsed<state::v1::ClusterRigFile>(*entry, "rig file " + key);
  auto bytes = std::make_shared<std::string>();
  bytes->reserve(manifest.size_bytes());
  for (std::uint32_t i = 0; i < manifest.piece_count(); ++i) {
    const std::optional<KvEntry> piece = files_.get(key + "." + std::to_string(i));
    if (!piece)
      throw IoError("NATS: rig file " + key + ": piece " + std::to_string(i) + " missing");
    *bytes += piece->value;
  }
  if (bytes->size() != manifest.size_bytes() || crc_of(*bytes) != manifest.crc32() ||
      content_key(*bytes) != key) {
    throw IoError("NATS: rig file " + key +
                  ": its pieces do not make the file (size, CRC or SHA-256)");
  }
  return bytes;
}

void ClusterRegistry::save_rig(const state::v1::ClusterRig& rig) {
  rigs_.put(rig_key(rig.record().rig_id()), rig.SerializeAsString());
}

std::optional<state::v1::ClusterRig> ClusterRegistry::rig(std::uint32_t rig_id) {
  const std::optional<KvEntry> entry = rigs_.get(rig_key(rig_id));
  if (!entry) return std::nullopt;
  return parsed<state::v1::ClusterRig>(*entry, rig_key(rig_id));
}

std::vector<std::uint32_t> ClusterRegistry::rig_ids() {
  std::vector<std::uint32_t> ids;
  for (const std::string& key : rigs_.keys()) {
    if (key.rfind("rig.", 0) != 0) continue;
    try {
      ids.push_back(static_cast<std::uint32_t>(std::stoul(key.substr(4))));
    } catch (const std::exception&) {
    }
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

void ClusterRegistry::remove_rig(std::uint32_t rig_id) {
  if (const std::optional<state::v1::ClusterRig> record = rig(rig_id))
    release_name(record->record().name());
  rigs_.erase(rig_key(rig_id));
  rigs_.erase(sequence_key(rig_id));
}

void ClusterRegistry::save_sequence(std::uint32_t rig_id, std::uint64_t sequence, bool is_final) {
  state::v1::ClusterRigSequence record;
  record.set_sequence(sequence);
  record.set_is_final(is_final);
  rigs_.put(sequence_key(rig_id), record.SerializeAsString());
}

std::optional<state::v1::ClusterRigSequence> ClusterRegistry::sequence(std::uint32_t rig_id) {
  const std::optional<KvEntry> entry = rigs_.get(sequence_key(rig_id));
  if (!entry) return std::nullopt;
  return parsed<state::v1::ClusterRigSequence>(*entry, sequence_key(rig_id));
}

void ClusterRegistry::save_actor(const state::v1::ActorRecord& record) {
  actors_.put("source." + std::to_string(record.source_id()), record.SerializeAsString());
}

}  // namespace facerelay::server
