// Control's part in a cluster (facerelayd --nats-node, cluster_node.h): the rigs this
// node takes over or gives up, and the actors' neutrals other nodes wrote.

#include <exception>
#include <memory>
#include <string>
#include <utility>

#include <spdlog/spdlog.h>

#include "server/actor_store.h"
#include "server/control.h"
#include "server/registry_store.h"
#include "server/rig_file_access.h"

namespace facerelay::server {

namespace fs = std::filesystem;

namespace {

std::string rig_label(const RigChannel& rig) {
  return "rig " + std::to_string(rig.id()) + " '" + rig.name() + "'";
}

}  // namespace

std::shared_ptr<RigChannel> Control::adopt_rig(const state::v1::RigRecord& record,
                                               std::shared_ptr<const std::string> bytes,
                                               std::uint64_t last_sequence, std::string& error) {
  const std::string what =
      "cluster: rig " + std::to_string(record.rig_id()) + " '" + record.name() + "'";
  const RegistryStore* store = context_.writer.rig_store();
  const fs::path folder =
      store ? store->rig_file_path(record.rig_id()).parent_path() : context_.staging_directory;
  std::unique_ptr<RemapStage> stage;
  try {
    StagedRigFile staged(folder, std::to_string(record.rig_id()) + ".rig");
    staged.write(*bytes);
    staged.finish();
    stage = context_.factory(staged.path());
  } catch (const std::exception& e) {
    error = what + ": its rig file does not load: " + e.what();
    return nullptr;
  }
  if (!stage) {
    error = what + ": the rig loader returned nothing";
    return nullptr;
  }
  auto rig = std::make_shared<RigChannel>(context_.io, record.rig_id(), record.name(),
                                          std::to_string(record.rig_id()) + ".rig", record.origin(),
                                          std::move(stage), context_.rig_context);
  rig->set_rig_file_bytes(std::move(bytes));
  rig->bind(record.source_id());
  rig->set_curve_driven(record.is_curve_driven());
  rig->set_last_sequence(last_sequence);
  if (const auto neutral = context_.neutrals.find(record.source_id())) {
    // Not in the registry yet: nothing else runs on its strand.
    if (const std::string failed = rig->calibrate(*neutral); !failed.empty())
      spdlog::error("{}: not calibrated, its actor's neutral does not apply: {}", what, failed);
  }
  if (const std::uint32_t other = context_.rigs.add(rig); other != 0) {
    error = what + ": this node has a rig of that name (id " + std::to_string(other) + ")";
    return nullptr;
  }
  return rig;
}

std::shared_ptr<RigChannel> Control::drop_rig(std::uint32_t rig_id) {
  std::shared_ptr<RigChannel> rig = context_.rigs.remove(rig_id);
  // After this no frame of the rig reaches a subscriber: its last_sequence() is final.
  if (rig) rig->unsubscribe_all();
  return rig;
}

void Control::apply_actor(const state::v1::ActorRecord& record) {
  std::shared_ptr<const MarkerSample> neutral;
  try {
    neutral = neutral_sample(record.neutral());
  } catch (const std::exception& e) {
    spdlog::error("cluster: the actor of source {}: skipped: {}", record.source_id(), e.what());
    return;
  }
  context_.neutrals.set(neutral);
  context_.ingest.reset_filter(record.source_id());
  for (const auto& rig : context_.rigs.bound_to(record.source_id())) {
    rig->post_calibrate(neutral, [label = rig_label(*rig)](const std::string& error) {
      if (!error.empty())
        spdlog::error("cluster: {}: not calibrated on its actor's neutral: {}", label, error);
    });
  }
}

}  // namespace facerelay::server
