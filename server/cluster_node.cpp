#include "server/cluster_node.h"

#include <algorithm>
#include <exception>
#include <utility>

#include <spdlog/spdlog.h>

#include "core/units.h"
#include "proto/wire/length_unit.h"

namespace facerelay::server {

namespace {

constexpr auto kActorPoll = std::chrono::milliseconds(100);

std::optional<std::uint32_t> rig_of_key(const std::string& key) {
  if (key.rfind("rig.", 0) != 0) return std::nullopt;
  try {
    return static_cast<std::uint32_t>(std::stoul(key.substr(4)));
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

std::string rig_label(std::uint32_t rig_id, const std::string& name) {
  return "rig " + std::to_string(rig_id) + " '" + name + "'";
}

}  // namespace

ClusterNode::ClusterNode(NatsConnection& connection, ClusterNodeOptions options, ClusterHost host,
                         RemoteSources* remote)
    : options_(std::move(options)),
      host_(std::move(host)),
      remote_(remote),
      registry_(connection, options_.lease),
      actors_watcher_(registry_.actors()),
      leases_(registry_.leases(), options_.node),
      renewed_at_(std::chrono::steady_clock::now()),
      thread_([this] { run(); }) {
  spdlog::info("facerelayd: cluster node '{}', lease {} ms", options_.node, options_.lease.count());
}

ClusterNode::~ClusterNode() {
  {
    std::lock_guard lock(stop_mutex_);
    is_stopping_ = true;
  }
  stop_.notify_all();
  thread_.join();
  std::vector<std::string> held;
  {
    std::lock_guard lock(leases_mutex_);
    held = leases_.held();
  }
  for (const std::string& key : held) {
    if (const auto id = rig_of_key(key)) {
      try {
        release(*id);
      } catch (const std::exception& e) {
        spdlog::warn("cluster: rig {} not released ({}); its lease runs out", *id, e.what());
      }
    }
  }
}

// ---------------------------------------------------------------------------------------
// The registry writer's calls

std::uint32_t ClusterNode::allocate_rig_id() { return registry_.allocate_rig_id(); }

v1::StatusCode ClusterNode::add_rig(const RigChannel& rig, const state::v1::RigRecord& record,
                                    std::string& error) {
  const std::uint32_t id = record.rig_id();
  try {
    if (const std::uint32_t other = registry_.claim_name(record.name(), id);
        other != 0 && other != id) {
      error = "a rig named '" + record.name() + "' exists in the cluster (id " +
              std::to_string(other) + ")";
      return v1::STATUS_CODE_ALREADY_EXISTS;
    }
    if (!rig.rig_file_bytes()) {
      registry_.release_name(record.name());
      error = "its rig file's bytes are not kept, the cluster cannot share it";
      return v1::STATUS_CODE_INTERNAL;
    }
    state::v1::ClusterRig shared;
    *shared.mutable_record() = record;
    shared.mutable_record()->set_rig_file(registry_.store_rig_file(*rig.rig_file_bytes()));
    shared.set_vertex_count(static_cast<std::uint32_t>(rig.vertex_count()));
    shared.set_unit(units_name(rig.units()));
    shared.set_has_curve_drive(rig.has_curve_drive());
    {
      // The lease before the record: no node sees the rig without an owner.
      std::lock_guard lock(leases_mutex_);
      if (!leases_.claim(ClusterRegistry::rig_key(id))) {
        error = "its lease cannot be taken: " + registry_.leases().last_error();
        return v1::STATUS_CODE_INTERNAL;
      }
      claimed_at_[id] = std::chrono::steady_clock::now();
    }
    registry_.save_rig(shared);
  } catch (const std::exception& e) {
    error = std::string("the cluster does not take it: ") + e.what();
    return v1::STATUS_CODE_INTERNAL;
  }
  return v1::STATUS_CODE_OK;
}

void ClusterNode::save_rig(const state::v1::RigRecord& record) {
  std::optional<state::v1::ClusterRig> shared = registry_.rig(record.rig_id());
  if (!shared) return;
  shared->mutable_record()->set_source_id(record.source_id());
  shared->mutable_record()->set_is_curve_driven(record.is_curve_driven());
  registry_.save_rig(*shared);
}

void ClusterNode::remove_rig(std::uint32_t rig_id) {
  registry_.remove_rig(rig_id);
  std::lock_guard lock(leases_mutex_);
  leases_.release(ClusterRegistry::rig_key(rig_id));
  claimed_at_.erase(rig_id);
}

void ClusterNode::save_actor(const state::v1::ActorRecord& record) {
  const std::string key = "source." + std::to_string(record.source_id());
  std::string value = record.SerializeAsString();
  {
    std::lock_guard lock(actors_mutex_);
    written_actors_[key] = value;  // before the write: the watcher may see it first
  }
  registry_.save_actor(record);
}

// ---------------------------------------------------------------------------------------
// The thread

void ClusterNode::run() {
  const auto period = std::max(options_.lease / 3, std::chrono::milliseconds(1));
  auto next_round = std::chrono::steady_clock::now();
  for (;;) {
    {
      std::lock_guard lock(stop_mutex_);
      if (is_stopping_) return;
    }
    const auto now = std::chrono::steady_clock::now();
    if (now >= next_round) {
      try {
        round();
      } catch (const std::exception& e) {
        spdlog::warn("cluster: round of node '{}' not finished: {}", options_.node, e.what());
      }
      next_round = now + period;
    }
    const auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(
        next_round - std::chrono::steady_clock::now());
    follow_actors(std::clamp(wait, std::chrono::milliseconds(1), kActorPoll));
  }
}

void ClusterNode::follow_actors(std::chrono::milliseconds wait) {
  const std::optional<KvUpdate> update = actors_watcher_.next(wait);
  if (!update || update->is_delete) return;
  {
    std::lock_guard lock(actors_mutex_);
    const auto it = written_actors_.find(update->key);
    if (it != written_actors_.end() && it->second == update->value) return;  // our own
  }
  state::v1::ActorRecord record;
  if (!record.ParseFromString(update->value)) {
    spdlog::error("cluster: the actor record {} does not parse; skipped", update->key);
    return;
  }
  spdlog::info("cluster: the actor of source {} changed; its rigs here recalibrate",
               record.source_id());
  host_.actor(record);
}

void ClusterNode::renew() {
  std::vector<std::uint32_t> lost;
  {
    std::lock_guard lock(leases_mutex_);
    for (const std::string& key : leases_.held()) {
      if (leases_.renew(key)) continue;
      if (const auto id = rig_of_key(key)) {
        lost.push_back(*id);
        claimed_at_.erase(*id);
      }
    }
  }
  renewed_at_ = std::chrono::steady_clock::now();
  for (const std::uint32_t id : lost) {
    leases_lost_.fetch_add(1, std::memory_order_relaxed);
    host_.drop(id);
    spdlog::warn("cluster: node '{}' lost the lease of rig {}: dropped here (another node owns it)",
                 options_.node, id);
  }
}

void ClusterNode::round() {
  registry_.nodes().put(options_.node, options_.node);
  renew();
  const std::vector<std::uint32_t> ids = registry_.rig_ids();
  const std::size_t live = std::max<std::size_t>(registry_.nodes().keys().size(), 1);
  nodes_live_.store(live);
  rigs_total_.store(ids.size());

  std::vector<std::uint32_t> unowned;
  for (const std::uint32_t id : ids) {
    std::optional<KvEntry> lease = registry_.leases().get(ClusterRegistry::rig_key(id));
    if (!lease || lease->value.empty()) unowned.push_back(id);
  }
  const std::size_t share = (ids.size() + live - 1) / live;
  const auto held_count = [this] {
    std::lock_guard lock(leases_mutex_);
    return leases_.held().size();
  };
  for (const std::uint32_t id : unowned) {
    if (held_count() >= share) break;
    adopt(id);
  }
  if (held_count() > share) {
    // One per round, the one held longest, not one taken within two leases.
    std::optional<std::uint32_t> oldest;
    const auto now = std::chrono::steady_clock::now();
    {
      std::lock_guard lock(leases_mutex_);
      auto best = now - 2 * options_.lease;
      for (const auto& [id, at] : claimed_at_) {
        if (at <= best && leases_.holds(ClusterRegistry::rig_key(id))) {
          best = at;
          oldest = id;
        }
      }
    }
    if (oldest) release(*oldest);
  }

  std::set<std::uint32_t> sources;
  std::vector<std::string> held;
  {
    std::lock_guard lock(leases_mutex_);
    held = leases_.held();
  }
  for (const std::string& key : held) {
    const auto id = rig_of_key(key);
    if (!id) continue;
    const std::shared_ptr<RigChannel> rig = host_.find(*id);
    if (!rig) continue;
    registry_.save_sequence(*id, rig->last_sequence(), false);
    if (rig->source_id() != 0) sources.insert(rig->source_id());
  }
  rigs_owned_.store(held.size());
  if (remote_) remote_->set_wanted(std::move(sources));

  // The view for list_rigs.
  std::vector<v1::RigInfo> view;
  for (const std::uint32_t id : ids) {
    const std::optional<state::v1::ClusterRig> shared = registry_.rig(id);
    if (!shared) continue;
    const state::v1::RigRecord& record = shared->record();
    v1::RigInfo& info = view.emplace_back();
    info.set_rig_id(id);
    info.set_name(record.name());
    info.set_vertex_count(shared->vertex_count());
    const std::optional<Units> units = parse_units(shared->unit());
    info.set_unit(units ? wire::length_unit(*units) : v1::LENGTH_UNIT_UNSPECIFIED);
    info.set_source_id(record.source_id());
    info.set_has_curve_drive(shared->has_curve_drive());
    info.set_drive(record.is_curve_driven() ? v1::RIG_DRIVE_CURVES : v1::RIG_DRIVE_MARKERS);
    if (const std::shared_ptr<RigChannel> rig = host_.find(id)) {
      info.set_is_calibrated(rig->is_calibrated());
      info.set_owner_node(options_.node);
    } else {
      info.set_is_calibrated(record.source_id() != 0 && host_.has_neutral(record.source_id()));
      std::optional<KvEntry> lease = registry_.leases().get(ClusterRegistry::rig_key(id));
      if (lease) info.set_owner_node(lease->value);
    }
  }
  std::lock_guard lock(view_mutex_);
  view_ = std::move(view);
}

void ClusterNode::adopt(std::uint32_t rig_id) {
  const std::string key = ClusterRegistry::rig_key(rig_id);
  {
    std::lock_guard lock(leases_mutex_);
    if (!leases_.claim(key)) return;  // another node was quicker
    claimed_at_[rig_id] = std::chrono::steady_clock::now();
  }
  const auto give_up = [&](const std::string& why) {
    spdlog::error("cluster: rig {} not taken over: {}", rig_id, why);
    std::lock_guard lock(leases_mutex_);
    leases_.release(key);
    claimed_at_.erase(rig_id);
  };
  std::optional<state::v1::ClusterRig> shared;
  std::shared_ptr<const std::string> bytes;
  std::optional<state::v1::ClusterRigSequence> sequence;
  try {
    shared = registry_.rig(rig_id);
    if (!shared) return give_up("its record is gone");
    bytes = registry_.load_rig_file(shared->record().rig_file());
    sequence = registry_.sequence(rig_id);
    const std::uint32_t source = shared->record().source_id();
    if (source != 0 && !host_.has_neutral(source)) {
      if (const std::optional<KvEntry> actor =
              registry_.actors().get("source." + std::to_string(source))) {
        state::v1::ActorRecord record;
        if (record.ParseFromString(actor->value)) host_.actor(record);
      }
    }
  } catch (const std::exception& e) {
    return give_up(e.what());
  }
  const bool is_final = sequence && sequence->is_final();
  const std::uint64_t last =
      !sequence ? 0 : sequence->sequence() + (is_final ? 0 : kTakeoverSequenceGap);
  std::string error;
  const std::shared_ptr<RigChannel> rig = host_.adopt(shared->record(), bytes, last, error);
  if (!rig) return give_up(error);
  takeovers_.fetch_add(1, std::memory_order_relaxed);
  spdlog::info("cluster: node '{}' owns {} now, source {}, {}", options_.node,
               rig_label(rig_id, shared->record().name()), shared->record().source_id(),
               !sequence  ? std::string("from sequence 1")
               : is_final ? "continuing after sequence " + std::to_string(last)
                          : "its owner gone: continuing after sequence " + std::to_string(last) +
                                " (" + std::to_string(sequence->sequence()) + " recorded + " +
                                std::to_string(kTakeoverSequenceGap) + ")");
  // Loading took a while: the other leases must not run out meanwhile.
  if (std::chrono::steady_clock::now() - renewed_at_ >= options_.lease / 3) renew();
}

void ClusterNode::release(std::uint32_t rig_id) {
  const std::shared_ptr<RigChannel> rig = host_.drop(rig_id);
  if (rig) registry_.save_sequence(rig_id, rig->last_sequence(), true);
  {
    std::lock_guard lock(leases_mutex_);
    leases_.release(ClusterRegistry::rig_key(rig_id));
    claimed_at_.erase(rig_id);
  }
  releases_.fetch_add(1, std::memory_order_relaxed);
  spdlog::info("cluster: node '{}' released rig {} at sequence {}", options_.node, rig_id,
               rig ? rig->last_sequence() : 0);
}

// ---------------------------------------------------------------------------------------
// Answers

void ClusterNode::list_rigs(v1::Reply& reply) const {
  v1::ListRigsResult& result = *reply.mutable_list_rigs();
  std::lock_guard lock(view_mutex_);
  for (const v1::RigInfo& info : view_) *result.add_rigs() = info;
  reply.set_status(v1::STATUS_CODE_OK);
  reply.set_message("list_rigs: " + std::to_string(view_.size()) + " rig(s) of the cluster");
}

void ClusterNode::add_metrics(MetricsText& m) const {
  const auto gauge = [&m](const char* name, const char* help, std::uint64_t value,
                          const char* type = "gauge") {
    m.family(name, type, help);
    m.sample(name, "", static_cast<double>(value));
  };
  gauge("facerelay_cluster_nodes_live", "Nodes with a heartbeat, this one included.",
        nodes_live_.load());
  gauge("facerelay_cluster_rigs_total", "Rigs of the cluster.", rigs_total_.load());
  gauge("facerelay_cluster_rigs_owned", "Rigs whose lease this node holds.", rigs_owned_.load());
  gauge("facerelay_cluster_takeovers_total", "Rigs this node took (claimed and loaded).",
        takeovers_.load(), "counter");
  gauge("facerelay_cluster_releases_total", "Rigs this node gave up to balance the cluster.",
        releases_.load(), "counter");
  gauge("facerelay_cluster_leases_lost_total",
        "Rigs dropped because their lease's renewal failed (another node owns them).",
        leases_lost_.load(), "counter");
}

}  // namespace facerelay::server
