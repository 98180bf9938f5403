#pragma once
// The ICT-FaceKit linear face model: a generic neutral and expression shapes whose
// differences from the neutral apply unchanged to any identity.

#include <Eigen/Core>
#include <cstddef>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace facerelay {

/// The linear expression model of the ICT face kit (units cm, +Y up, +Z forward).
///
/// With the generic neutral N (#V by 3) and the expression shapes E_e, the deltas are
/// Δ_e = E_e − N, and a face of identity I (#V by 3, same topology) under expression
/// weights w (#E) is
///
///     S(I, w) = I + Σ_e w_e Δ_e.
///
/// The deltas are held as one dense (3·#V) by #E float matrix, one column per
/// expression (x, y, z of vertex v at rows 3v, 3v+1, 3v+2): about half of the deltas'
/// entries are non-zero (the shapes are stored rounded to 1e-5 cm, so the rounding
/// differs from the neutral's almost everywhere they move at all), which makes a sparse
/// form no smaller. Float keeps the deltas to about 1e-7 of their size (under 1e-6 cm);
/// sums are accumulated in double. For the ICT head: 26,719 vertices, 53 expressions,
/// 17 MB.
///
/// Load once; evaluate() and evaluate_at() do not allocate once `out` has its size and
/// may be called from several threads at once.
class FaceModel {
 public:
  /// Loads a kit folder: `generic_neutral_mesh.obj` (vertices and faces) and every
  /// `expressions/*.obj` (vertices only, the neutral's vertex order). Expressions are
  /// ordered by name; an expression's name is its file name without `.obj`.
  /// \throw IoError when a file cannot be read.
  /// \throw InvalidInputError naming the folder or file: no expressions folder, no
  ///        expression, an expression whose vertex count differs from the neutral's.
  explicit FaceModel(const std::filesystem::path& kit_dir);

  /// A model from meshes in memory (small models in tests).
  /// \pre `names.size() == expressions.size()`, every expression #V by 3 like the neutral.
  /// \throw InvalidInputError when the preconditions do not hold or a name repeats.
  FaceModel(PolygonMesh neutral, std::vector<std::string> names,
            const std::vector<Vertices>& expressions);

  std::size_t vertex_count() const { return neutral_.vertex_count(); }
  std::size_t expression_count() const { return names_.size(); }
  /// Expression names in model order (the order of every weight vector).
  const std::vector<std::string>& expression_names() const { return names_; }
  /// Index of the named expression, or -1 when the model has none of that name.
  int expression_index(const std::string& name) const;

  /// The generic neutral: #V by 3 positions and the faces of the topology.
  const PolygonMesh& neutral() const { return neutral_; }
  /// The deltas: (3·#V) by #E, column e is Δ_e with vertex v's x, y, z at rows 3v..3v+2.
  const Eigen::MatrixXf& deltas() const { return deltas_; }
  /// Δ_e as #V by 3 (allocates; for inspection and tests).
  Vertices delta(std::size_t e) const;
  /// Bytes held by the deltas.
  std::size_t delta_bytes() const {
    return static_cast<std::size_t>(deltas_.size()) * sizeof(float);
  }

  /// out = identity + Σ_e weights[e] Δ_e for every vertex. Expressions of weight zero
  /// cost nothing.
  /// \param identity #V by 3
  /// \param weights #E, in expression_names() order
  /// \param out resized to #V by 3 when its size differs (the only allocation)
  /// \throw InvalidInputError when identity is not #V by 3 or weights not #E long.
  void evaluate(const Vertices& identity, std::span<const double> weights, Vertices& out) const;

  /// The same at selected vertices only: row i of out is vertex `vertex_indices[i]` of
  /// S(identity, weights). Touches only those vertices' rows of the deltas.
  /// \param identity #V by 3
  /// \param vertex_indices #S indices in [0, #V)
  /// \param out resized to #S by 3 when its size differs (the only allocation)
  /// \throw InvalidInputError when sizes disagree or an index is out of range.
  void evaluate_at(const Vertices& identity, std::span<const double> weights,
                   std::span<const int> vertex_indices, Vertices& out) const;

 private:
  void check_arguments(const Vertices& identity, std::span<const double> weights,
                       const char* function) const;

  PolygonMesh neutral_;
  std::vector<std::string> names_;
  Eigen::MatrixXf deltas_;  // (3·#V) by #E
};

}  // namespace facerelay
