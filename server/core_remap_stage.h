#pragma once
// The daemon's RemapStage backed by core's rig runtime: a rig file read with read_rig and
// applied frame by frame by a facerelay::Remapper.

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "core/remapper.h"
#include "server/remap_stage.h"

namespace facerelay::server {

/// Loads the rig file at `path` (read_rig: checksummed, validated) and wraps it in a
/// Remapper with `options`. The stage must be calibrated before its first frame; until
/// then apply() throws std::logic_error, which the server counts per rig.
/// \throw facerelay::IoError or InvalidInputError naming the file when it cannot be loaded.
std::unique_ptr<RemapStage> load_core_remap_stage(const std::filesystem::path& path,
                                                  const RemapperOptions& options = {});

/// The RigFileCheck of core's rig files (core/rig_file.h): the "FRRG" magic and a format
/// version this build reads.
std::string core_rig_file_check(std::string_view head);

/// A factory for Server that loads every rig with load_core_remap_stage(path, options).
RemapStageFactory core_remap_stage_factory(const RemapperOptions& options = {});

}  // namespace facerelay::server
