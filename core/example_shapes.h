#pragma once
// A rig's named example shapes: the motions of the target's example poses (example
// minus neutral), kept whole so that a rig whose examples are blendshapes can be driven
// by blendshape weights directly (curve_drive.h), with no markers.

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace facerelay {

/// #E named shapes of a mesh of #V vertices, in the rig's unit.
struct ExampleShapes {
  std::vector<std::string> names;  ///< #E, e.g. the file names of `--examples` ("jawOpen")
  /// 3·#V by #E: column e is shape e's motion, x y z per vertex (the rest's layout).
  Eigen::MatrixXf deltas;

  std::size_t example_count() const { return names.size(); }
  /// Checks that the deltas are 3·vertex_count by #E and finite, and that no name repeats
  /// or is empty.
  /// \throw InvalidInputError naming `what` and the broken field.
  void check(const std::string& what, std::uint32_t vertex_count) const;
};

/// Names equal, deltas bit for bit.
bool operator==(const ExampleShapes& a, const ExampleShapes& b);

}  // namespace facerelay
