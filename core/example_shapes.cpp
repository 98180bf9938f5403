#include "core/example_shapes.h"

#include <set>

#include "core/errors.h"

namespace facerelay {

void ExampleShapes::check(const std::string& what, std::uint32_t vertex_count) const {
  const auto fail = [&](const std::string& problem) {
    throw InvalidInputError(what + ": example shapes: " + problem);
  };
  if (deltas.rows() != 3 * static_cast<Eigen::Index>(vertex_count) ||
      deltas.cols() != static_cast<Eigen::Index>(names.size())) {
    fail("deltas are " + std::to_string(deltas.rows()) + " by " + std::to_string(deltas.cols()) +
         ", want " + std::to_string(3 * static_cast<std::uint64_t>(vertex_count)) + " by " +
         std::to_string(names.size()));
  }
  std::set<std::string> seen;
  for (const std::string& name : names) {
    if (name.empty()) fail("an example has no name");
    if (!seen.insert(name).second) fail("example '" + name + "' repeats");
  }
  if (!deltas.allFinite()) fail("a delta is not finite");
}

bool operator==(const ExampleShapes& a, const ExampleShapes& b) {
  return a.names == b.names && a.deltas.rows() == b.deltas.rows() &&
         a.deltas.cols() == b.deltas.cols() && a.deltas == b.deltas;
}

}  // namespace facerelay
