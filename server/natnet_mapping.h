#pragma once
// The mapping file of the NatNet client: which of the stage's labeled markers feed which
// marker of the layout, and in which unit the source's frames are published.
//
//   {
//     "format": "facerelay-natnet-mapping",
//     "source_name": "optitrack-stage-a",        (optional; default "natnet")
//     "unit": "cm",                              (mm, cm or m: the source's unit; NatNet
//                                                 sends metres, converted to it)
//     "frame_rate_hz": 120,                      (optional, the nominal rate; default 0)
//     "layout_file": "animface41.json",          (optional, relative to this file: every
//                                                 "layout" name must be one of its markers)
//     "markers": [
//       {"stage": "Face:Chin", "layout": "Chin"},  (a marker set's marker, by name)
//       {"stage": "Nose", "layout": "Nose"},       (a name unique over the marker sets)
//       {"id": 196609, "layout": "Chin_L1"}        (a labeled marker id: model << 16 | member)
//     ]
//   }
//
// The source's markers are the "layout" names in the file's order. A stage name resolves
// through the server's model definitions (NAT_MODELDEF): marker set s (counted from 1 in
// the definitions' order, Motive's "all" set excepted) and its marker m (from 1) are the
// labeled marker id s << 16 | m, the numbering facerelay-replay --natnet serves. An id
// entry needs no definitions; prefer ids for a server that numbers its models otherwise.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/units.h"
#include "proto/wire/natnet_packet.h"

namespace facerelay::server {

/// A mapping file that cannot be used; the message names the file, the entry and the
/// offending value (an unknown layout name lists the layout's names).
class NatnetMappingError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// One marker of the source: where it comes from on the stage.
struct NatnetMappingEntry {
  std::string layout_name;
  std::string stage_name;          ///< "Set:Marker" or "Marker"; empty for an id entry
  std::optional<std::int32_t> id;  ///< an id entry's labeled marker id
};

/// A parsed mapping file.
struct NatnetMapping {
  std::string source_name = "natnet";
  Units units = Units::Metres;
  double frame_rate_hz = 0.0;
  std::vector<NatnetMappingEntry> markers;  ///< #M, the source's marker order
};

/// Reads a mapping file.
/// \throw NatnetMappingError for a file that cannot be read or parsed, a missing or
///        unknown field, a duplicate layout name, stage name or id, or a layout name the
///        layout_file does not have.
NatnetMapping read_natnet_mapping(const std::filesystem::path& path);

/// The labeled marker id of every entry of `mapping`, resolved through `definitions`;
/// an entry whose stage name the definitions do not have stays empty and is described
/// in `unresolved` (one line per entry, naming the sets the definitions hold).
std::vector<std::optional<std::int32_t>> resolve_natnet_ids(
    const NatnetMapping& mapping, const wire::natnet::ModelDefinitions& definitions,
    std::vector<std::string>& unresolved);

}  // namespace facerelay::server
