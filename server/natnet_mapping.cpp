#include "server/natnet_mapping.h"

#include <fstream>
#include <iterator>
#include <limits>
#include <set>

#include <nlohmann/json.hpp>

#include "core/marker_layout.h"

namespace facerelay::server {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::filesystem::path& path, const std::string& what) {
  throw NatnetMappingError("natnet mapping '" + path.string() + "': " + what);
}

std::string joined(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

}  // namespace

NatnetMapping read_natnet_mapping(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) fail(path, "cannot be read");
  json j;
  try {
    j = json::parse(std::string(std::istreambuf_iterator<char>(in), {}));
  } catch (const json::exception& e) {
    fail(path, std::string("is not JSON: ") + e.what());
  }
  if (!j.is_object() || j.value("format", "") != "facerelay-natnet-mapping") {
    fail(path, "needs \"format\": \"facerelay-natnet-mapping\"");
  }
  static const std::set<std::string> kKeys = {"format",        "source_name", "unit",
                                              "frame_rate_hz", "layout_file", "markers"};
  for (const auto& [key, value] : j.items()) {
    if (!kKeys.count(key)) fail(path, "unknown field \"" + key + "\"");
  }
  NatnetMapping mapping;
  try {
    if (j.contains("source_name")) mapping.source_name = j.at("source_name").get<std::string>();
    if (!j.contains("unit")) fail(path, "needs \"unit\" (mm, cm or m), the source's unit");
    const std::string unit = j.at("unit").get<std::string>();
    const std::optional<Units> units = parse_units(unit);
    if (!units) fail(path, "\"unit\": '" + unit + "' is not mm, cm or m");
    mapping.units = *units;
    if (j.contains("frame_rate_hz")) {
      mapping.frame_rate_hz = j.at("frame_rate_hz").get<double>();
      if (!(mapping.frame_rate_hz >= 0.0)) fail(path, "\"frame_rate_hz\" must be at least 0");
    }
    std::optional<MarkerLayout> layout;
    if (j.contains("layout_file")) {
      std::filesystem::path layout_path = j.at("layout_file").get<std::string>();
      if (layout_path.is_relative()) layout_path = path.parent_path() / layout_path;
      try {
        layout = read_marker_layout(layout_path);
      } catch (const std::exception& e) {
        fail(path, "layout_file '" + layout_path.string() + "': " + e.what());
      }
    }
    if (!j.contains("markers") || !j.at("markers").is_array() || j.at("markers").empty()) {
      fail(path, "needs a non-empty \"markers\" array");
    }
    std::set<std::string> layout_names, stage_names;
    std::set<std::int32_t> ids;
    std::size_t index = 0;
    for (const json& m : j.at("markers")) {
      const std::string where = "markers[" + std::to_string(index++) + "]";
      if (!m.is_object() || !m.contains("layout"))
        fail(path, where + " needs \"layout\", the layout's marker name");
      for (const auto& [key, value] : m.items()) {
        if (key != "layout" && key != "stage" && key != "id")
          fail(path, where + ": unknown field \"" + key + "\"");
      }
      NatnetMappingEntry entry;
      entry.layout_name = m.at("layout").get<std::string>();
      if (entry.layout_name.empty()) fail(path, where + ": empty \"layout\" name");
      if (m.contains("stage") == m.contains("id"))
        fail(path, where + " ('" + entry.layout_name + "') needs one of \"stage\" and \"id\"");
      if (m.contains("stage")) {
        entry.stage_name = m.at("stage").get<std::string>();
        if (entry.stage_name.empty()) fail(path, where + ": empty \"stage\" name");
        if (!stage_names.insert(entry.stage_name).second)
          fail(path, where + ": stage marker '" + entry.stage_name + "' is mapped twice");
      } else {
        const std::int64_t id = m.at("id").get<std::int64_t>();
        if (id < std::numeric_limits<std::int32_t>::min() ||
            id > std::numeric_limits<std::int32_t>::max()) {
          fail(path, where + ": id " + std::to_string(id) + " is not a 32-bit labeled marker id");
        }
        entry.id = static_cast<std::int32_t>(id);
        if (!ids.insert(*entry.id).second)
          fail(path, where + ": id " + std::to_string(id) + " is mapped twice");
      }
      if (!layout_names.insert(entry.layout_name).second)
        fail(path, where + ": layout marker '" + entry.layout_name + "' is mapped twice");
      if (layout && layout->marker_index(entry.layout_name) < 0) {
        std::vector<std::string> known;
        for (const LayoutMarker& lm : layout->markers) known.push_back(lm.name);
        fail(path, where + ": '" + entry.layout_name + "' is no marker of layout '" + layout->name +
                       "' (its markers: " + joined(known) + ")");
      }
      mapping.markers.push_back(std::move(entry));
    }
  } catch (const json::exception& e) {
    fail(path, std::string("a field has the wrong type: ") + e.what());
  }
  return mapping;
}

std::vector<std::optional<std::int32_t>> resolve_natnet_ids(
    const NatnetMapping& mapping, const wire::natnet::ModelDefinitions& definitions,
    std::vector<std::string>& unresolved) {
  unresolved.clear();
  std::vector<std::optional<std::int32_t>> ids(mapping.markers.size());
  std::vector<std::string> sets;
  for (const auto& set : definitions.marker_sets) sets.push_back(set.name);
  for (std::size_t i = 0; i < mapping.markers.size(); ++i) {
    const NatnetMappingEntry& entry = mapping.markers[i];
    if (entry.id) {
      ids[i] = entry.id;
      continue;
    }
    const std::size_t colon = entry.stage_name.find(':');
    const std::string set_name =
        colon == std::string::npos ? std::string() : entry.stage_name.substr(0, colon);
    const std::string marker_name =
        colon == std::string::npos ? entry.stage_name : entry.stage_name.substr(colon + 1);
    std::size_t matches = 0;
    for (std::size_t s = 0; s < definitions.marker_sets.size() && s < 0xffff; ++s) {
      const auto& set = definitions.marker_sets[s];
      if (set_name.empty() ? set.name == "all" : set.name != set_name) continue;
      for (std::size_t m = 0; m < set.marker_names.size() && m < 0xffff; ++m) {
        if (set.marker_names[m] != marker_name) continue;
        if (matches++ == 0) {
          ids[i] = wire::natnet::labeled_marker_id(static_cast<std::uint16_t>(s + 1),
                                                   static_cast<std::uint16_t>(m + 1));
        }
      }
    }
    if (matches == 1) continue;
    ids[i].reset();
    unresolved.push_back("'" + entry.stage_name + "' (for '" + entry.layout_name + "') " +
                         (matches == 0 ? "is in none" : "is in several") +
                         " of the server's marker sets (" + joined(sets) + ")");
  }
  return ids;
}

}  // namespace facerelay::server
