#pragma once
// TRC files (Motion Analysis / OpenSim tab-separated marker text), read and written.

#include <filesystem>

#include "core/take.h"

namespace facerelay {

/// Reads a TRC take. Empty coordinate fields are missing markers (invalid); a row with
/// fewer fields than the header promises is an error. Units from the header's Units
/// column; times from the Time column.
/// \throw IoError when it cannot be read.
/// \throw InvalidInputError naming the file, line and field when malformed (header
///        counts that disagree with the data, a non-numeric field, an unknown unit).
Take read_trc(const std::filesystem::path& path);

/// Writes the markers of `take` as TRC (invalid markers as empty fields).
void write_trc(const std::filesystem::path& path, const Take& take);

}  // namespace facerelay
