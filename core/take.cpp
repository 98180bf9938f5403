#include "core/take.h"

#include <algorithm>
#include <unordered_set>

#include "core/errors.h"

namespace facerelay {

namespace {

int index_of(const std::vector<std::string>& names, const std::string& name) {
  const auto it = std::find(names.begin(), names.end(), name);
  return it == names.end() ? -1 : static_cast<int>(it - names.begin());
}

void check_unique(const std::vector<std::string>& names, const char* what) {
  std::unordered_set<std::string> seen;
  for (const auto& n : names) {
    if (!seen.insert(n).second) {
      throw InvalidInputError(std::string("Take::check: duplicate ") + what + " name '" + n + "'");
    }
  }
}

void check_size(std::size_t actual, std::size_t expected, const char* what) {
  if (actual != expected) {
    throw InvalidInputError(std::string("Take::check: ") + what + " has " + std::to_string(actual) +
                            " entries, expected " + std::to_string(expected));
  }
}

}  // namespace

int Take::marker_index(const std::string& name) const { return index_of(marker_names, name); }

int Take::channel_index(const std::string& name) const { return index_of(channel_names, name); }

void Take::check() const {
  if (!(rate_hz > 0.0)) {
    throw InvalidInputError("Take::check: frame rate must be positive, got " +
                            std::to_string(rate_hz));
  }
  check_unique(marker_names, "marker");
  check_unique(channel_names, "channel");
  const std::size_t n = frame_count();
  check_size(timecodes.size(), n, "timecodes");
  check_size(frame_valid.size(), n, "frame_valid");
  check_size(positions.size(), n * marker_count(), "positions");
  check_size(valid.size(), n * marker_count(), "valid");
  check_size(channels.size(), n * channel_count(), "channels");
}

void convert_units(Take& take, Units to) {
  if (take.units == to) return;
  const double scale = unit_scale(take.units, to);
  for (Eigen::Vector3d& p : take.positions) p = scale * p;
  take.units = to;
}

}  // namespace facerelay
