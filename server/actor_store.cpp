#include "server/actor_store.h"

#include <algorithm>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <system_error>

#include <spdlog/spdlog.h>

#include "core/errors.h"
#include "server/registry_store.h"

namespace facerelay::server {

namespace fs = std::filesystem;

state::v1::ActorRecord actor_record(const MarkerSample& neutral) {
  state::v1::ActorRecord record;
  record.set_source_id(neutral.description->source_id);
  state::v1::Calibration& c = *record.mutable_neutral();
  c.set_source_id(neutral.description->source_id);
  for (const std::string& name : neutral.description->marker_names) c.add_marker_names(name);
  for (const float x : neutral.positions) c.add_positions(x);
  c.set_validity(std::string(neutral.validity.begin(), neutral.validity.end()));
  if (neutral.description->units) c.set_unit(units_name(*neutral.description->units));
  return record;
}

std::shared_ptr<const MarkerSample> neutral_sample(const state::v1::Calibration& calibration,
                                                   std::optional<Units> fallback_units) {
  const auto marker_count = static_cast<std::size_t>(calibration.marker_names_size());
  if (static_cast<std::size_t>(calibration.positions_size()) != 3 * marker_count ||
      calibration.validity().size() != marker_count) {
    throw std::invalid_argument("the saved neutral has " +
                                std::to_string(calibration.positions_size()) + " coordinates and " +
                                std::to_string(calibration.validity().size()) +
                                " validity bytes for " + std::to_string(marker_count) + " markers");
  }
  auto description = std::make_shared<Description>();
  description->source_id = calibration.source_id();
  description->marker_names.assign(calibration.marker_names().begin(),
                                   calibration.marker_names().end());
  if (calibration.unit().empty()) {
    description->units = fallback_units;
  } else {
    description->units = parse_units(calibration.unit());
    if (!description->units) {
      throw std::invalid_argument("the saved neutral names an unknown unit '" + calibration.unit() +
                                  "'");
    }
  }
  auto sample = std::make_shared<MarkerSample>();
  sample->description = std::move(description);
  sample->positions.assign(calibration.positions().begin(), calibration.positions().end());
  sample->validity.assign(calibration.validity().begin(), calibration.validity().end());
  return sample;
}

ActorStore::ActorStore(const fs::path& state_directory) : directory_(state_directory / "actors") {
  std::error_code ec;
  fs::create_directories(directory_, ec);
  if (ec) {
    throw IoError("ActorStore: cannot create '" + directory_.string() + "': " + ec.message());
  }
}

void ActorStore::save(const state::v1::ActorRecord& record) const {
  write_file_atomically(directory_ / (std::to_string(record.source_id()) + ".record"),
                        framed_record(record));
}

std::vector<state::v1::ActorRecord> ActorStore::load(std::vector<std::string>& skipped) const {
  std::vector<state::v1::ActorRecord> records;
  std::error_code ec;
  for (const fs::directory_entry& entry : fs::directory_iterator(directory_, ec)) {
    const fs::path& path = entry.path();
    const std::string name = "actors/" + path.filename().string();
    if (path.extension() == ".tmp") {  // a write that did not finish
      fs::remove(path, ec);
      continue;
    }
    if (path.extension() != ".record") continue;
    std::ifstream in(path, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    state::v1::ActorRecord record;
    std::string error = in.bad() ? "cannot read" : parse_framed_record(bytes, record);
    if (error.empty() && path.stem() != std::to_string(record.source_id())) {
      error = "names source " + std::to_string(record.source_id());
    }
    if (!error.empty()) {
      spdlog::error("state directory: {}: skipped: {}", name, error);
      skipped.push_back(name + ": " + error);
      continue;
    }
    records.push_back(std::move(record));
  }
  std::sort(records.begin(), records.end(),
            [](const auto& a, const auto& b) { return a.source_id() < b.source_id(); });
  return records;
}

}  // namespace facerelay::server
