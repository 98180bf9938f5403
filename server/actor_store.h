#pragma once
// The actors' neutrals on disk, beside the rig registry in the state directory:
//
//   actors/<source_id>.record   ActorRecord (proto/state.proto): the source's neutral
//
// framed and written atomically like the rig records (registry_store.h). A record that
// does not check out is logged and skipped; the rest still loads.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "proto/state.pb.h"
#include "server/marker_sample.h"

namespace facerelay::server {

/// The record of an actor's neutral.
state::v1::ActorRecord actor_record(const MarkerSample& neutral);

/// The neutral a saved calibration holds, with a description of its own (source id,
/// marker names, unit; revision 0). `fallback_units` is used for an old record that
/// names no unit.
/// \throw std::invalid_argument when its sizes disagree or its unit is unknown.
std::shared_ptr<const MarkerSample> neutral_sample(const state::v1::Calibration& calibration,
                                                   std::optional<Units> fallback_units = {});

/// The actors' records in one state directory. Thread-safe like RegistryStore.
class ActorStore {
 public:
  /// Creates `<state_directory>/actors` when missing.
  /// \throw facerelay::IoError naming the folder when it cannot be created.
  explicit ActorStore(const std::filesystem::path& state_directory);

  /// Writes `record` as `actors/<source_id>.record`, atomically. \throw facerelay::IoError
  void save(const state::v1::ActorRecord& record) const;

  /// Every record that checks out, by source id; `skipped` gets one line per file left out.
  std::vector<state::v1::ActorRecord> load(std::vector<std::string>& skipped) const;

 private:
  std::filesystem::path directory_;
};

}  // namespace facerelay::server
