#pragma once
// The daemon's RemapStage backed by core's rig runtime: a rig file read with read_rig and
// applied frame by frame by a facerelay::Remapper.

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "core/remapper.h"
#include "server/remap_stage.h"
#include "server/shared_rigs.h"

namespace facerelay::server {

/// Loads the rig file at `path` (read_rig_bytes: checksummed, validated) and wraps it in
/// a Remapper with `options`: the rig and its compiled weights shared with every other
/// stage `rigs` made of the same bytes, the calibration and scratch the stage's own. The
/// stage must be calibrated before its first frame; until then apply() throws
/// std::logic_error, which the server counts per rig.
/// \throw facerelay::IoError or InvalidInputError naming the file when it cannot be loaded.
std::unique_ptr<RemapStage> load_core_remap_stage(const std::filesystem::path& path,
                                                  SharedRigs& rigs,
                                                  const RemapperOptions& options = {});
/// The same with a rig of its own.
std::unique_ptr<RemapStage> load_core_remap_stage(const std::filesystem::path& path,
                                                  const RemapperOptions& options = {});

/// The RigFileCheck of core's rig files (core/rig_file.h): the "FRRG" magic and a format
/// version this build reads.
std::string core_rig_file_check(std::string_view head);

/// A factory for Server that loads every rig with load_core_remap_stage(path, *rigs,
/// options): one copy of each rig file's contents however often it is registered. A null
/// `rigs` makes the factory its own.
RemapStageFactory core_remap_stage_factory(const RemapperOptions& options = {},
                                           std::shared_ptr<SharedRigs> rigs = nullptr);

}  // namespace facerelay::server
