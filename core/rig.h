#pragma once
// The compiled rig: everything the per-frame runtime (Remapper) needs, built once from a
// target mesh, its marker layout and build_weights' result, and stored in a rig file
// (rig_file.h). A frame is `v = rest + W · m1` (SPEC.md, "a rig compiles to a sparse
// weight matrix plus per-key-point 3×3 matrices"); the 3×3 matrices of eq. (6) depend on
// the actor and are made by Remapper::calibrate, not stored here.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/drawable_mesh.h"
#include "core/example_correction.h"
#include "core/example_shapes.h"
#include "core/marker_layout.h"
#include "core/mesh.h"
#include "core/rig_builder.h"
#include "core/units.h"
#include "core/weight_matrix.h"

namespace facerelay {

/// What build_weights reported when the rig was made (kept for tools and logs; the
/// runtime does not read it).
struct RigMetadata {
  int folded = 0;             ///< folded triangles of the parameterization
  int sphere_iterations = 0;  ///< spherical_parameterization's sweeps
  int mask_fallbacks = 0;     ///< rows the lip masks emptied
  RigBuildTimings timings;    ///< seconds per build step
  std::string options;        ///< the build options as text (rig_build_options_summary)
};

/// Field-by-field equality (timings bit for bit).
bool operator==(const RigMetadata& a, const RigMetadata& b);

/// A compiled rig. #K markers (the layout's order, which is also the order of W's
/// columns and of every frame's markers), #V vertices of the input mesh (its order is
/// the order of every output buffer).
struct Rig {
  std::string name;
  std::vector<std::string> marker_names;  ///< #K, layout order
  std::vector<int> marker_vertices;       ///< #K vertex indices into the input mesh
  std::vector<int> rigid_markers;         ///< head-stable markers, indices into the #K
  Triangles key_triangles;                ///< #T by 3 marker indices, CCW from outside
  std::uint32_t vertex_count = 0;         ///< #V of the input mesh
  /// The unit of every length of the rig: `rest`, `key_rest`, the correction's basis, and
  /// so of every frame it outputs; frames of markers must be given in it too.
  Units units = Units::Centimetres;
  std::vector<float> rest;  ///< 3·#V: the target's rest positions, x y z per vertex
  Vertices key_rest;        ///< #K by 3: the rest positions of the key points
  WeightMatrix W;           ///< #V by #K, the kernel's form
  /// Added after W: out += U · (Q · m1), learnt from the target's example poses
  /// (example_correction.h); empty (rank 0) for the paper's method alone.
  ExampleCorrection correction;
  std::optional<RigMetadata> metadata;  ///< empty when not known
  /// The target's faces for drawing (its #V vertices, positions in `rest`); empty for a
  /// rig from a file of version 4 or older, or a target without faces.
  std::optional<DrawableMesh> mesh;
  /// The target's example shapes in full (`facerelay-rig build --examples`), for driving
  /// the rig by blendshape curves (curve_drive.h); empty for a rig from a file of version
  /// 5 or older, one built without examples or with --no-curve-drive.
  std::optional<ExampleShapes> shapes;

  std::size_t marker_count() const { return marker_names.size(); }
  /// Checks the invariants every consumer relies on: sizes agree (rest 3·#V, key_rest
  /// #K by 3, W #V by #K with well-formed rows and columns below #K), indices in range,
  /// positions and weights finite, the drawable mesh (if any) of #V vertices and valid
  /// (DrawableMesh::check), the example shapes (if any) of #V vertices (ExampleShapes::check).
  /// \throw InvalidInputError naming `what` (a function or file) and the broken field.
  void check(const std::string& what) const;
};

/// Field-by-field equality (positions and weights bit for bit).
bool operator==(const Rig& a, const Rig& b);

/// The build options as one line of text, e.g. for RigMetadata::options.
std::string rig_build_options_summary(const RigBuildOptions& options);

/// Assembles a rig: marker names, vertices and rigid markers from `layout`, the key
/// triangles build_weights used (the layout's or the automatic ones); rest positions from
/// `target` (float for the kernel, the key points' in double); W compiled by
/// weight_matrix(build.W); metadata from `build` (with `options_summary` as its text); the
/// drawable mesh drawable_mesh(target, attributes) when the target has faces.
/// \param target     the mesh build_weights was given, #V vertices
/// \param layout     the layout build_weights was given (#K markers)
/// \param build      build_weights(target, layout, …)
/// \param name       the rig's name (free text)
/// \param attributes the target file's UVs, normals and parts (read_obj), or none
/// \throw InvalidInputError naming make_rig when W is not #V by #K, the layout does not
///        fit the mesh (MarkerLayout::check) or the build has no key triangles; naming
///        drawable_mesh when `attributes` do not fit the target.
Rig make_rig(const PolygonMesh& target, const MarkerLayout& layout, const BuildResult& build,
             std::string name = {}, std::string options_summary = {},
             const MeshAttributes& attributes = {});

}  // namespace facerelay
