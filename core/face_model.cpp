#include "core/face_model.h"

#include <algorithm>
#include <string>
#include <system_error>
#include <unordered_set>
#include <utility>

#include "core/errors.h"
#include "core/obj.h"

namespace facerelay {

namespace {

/// The expression files of a kit, sorted by name.
std::vector<std::filesystem::path> expression_files(const std::filesystem::path& kit_dir) {
  const std::filesystem::path folder = kit_dir / "expressions";
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec)) {
    throw InvalidInputError("FaceModel: kit folder '" + kit_dir.string() +
                            "' has no expressions/ folder");
  }
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(folder)) {
    if (entry.is_regular_file() && entry.path().extension() == ".obj")
      files.push_back(entry.path());
  }
  if (files.empty()) {
    throw InvalidInputError("FaceModel: no expression OBJ in '" + folder.string() + "'");
  }
  std::sort(files.begin(), files.end(),
            [](const auto& a, const auto& b) { return a.stem().string() < b.stem().string(); });
  return files;
}

/// Writes E − N into column `e` of the deltas.
void store_delta(const Vertices& neutral, const Vertices& expression, std::size_t e,
                 Eigen::MatrixXf& deltas) {
  const Eigen::Index n = neutral.rows();
  for (Eigen::Index v = 0; v < n; ++v) {
    for (int c = 0; c < 3; ++c) {
      deltas(3 * v + c, static_cast<Eigen::Index>(e)) =
          static_cast<float>(expression(v, c) - neutral(v, c));
    }
  }
}

}  // namespace

FaceModel::FaceModel(const std::filesystem::path& kit_dir) {
  const auto files = expression_files(kit_dir);
  neutral_ = read_obj(kit_dir / "generic_neutral_mesh.obj");
  const Eigen::Index n = neutral_.V.rows();
  deltas_.resize(3 * n, static_cast<Eigen::Index>(files.size()));
  names_.reserve(files.size());
  for (std::size_t e = 0; e < files.size(); ++e) {
    const Vertices expression = read_obj_vertices(files[e]);
    if (expression.rows() != n) {
      throw InvalidInputError("FaceModel: expression '" + files[e].string() + "' has " +
                              std::to_string(expression.rows()) + " vertices, the neutral " +
                              std::to_string(n));
    }
    store_delta(neutral_.V, expression, e, deltas_);
    names_.push_back(files[e].stem().string());
  }
}

FaceModel::FaceModel(PolygonMesh neutral, std::vector<std::string> names,
                     const std::vector<Vertices>& expressions)
    : neutral_(std::move(neutral)), names_(std::move(names)) {
  if (names_.size() != expressions.size()) {
    throw InvalidInputError("FaceModel: " + std::to_string(names_.size()) + " names for " +
                            std::to_string(expressions.size()) + " expressions");
  }
  std::unordered_set<std::string> seen;
  for (const auto& name : names_) {
    if (!seen.insert(name).second) {
      throw InvalidInputError("FaceModel: duplicate expression name '" + name + "'");
    }
  }
  const Eigen::Index n = neutral_.V.rows();
  deltas_.resize(3 * n, static_cast<Eigen::Index>(expressions.size()));
  for (std::size_t e = 0; e < expressions.size(); ++e) {
    if (expressions[e].rows() != n) {
      throw InvalidInputError("FaceModel: expression '" + names_[e] + "' has " +
                              std::to_string(expressions[e].rows()) + " vertices, the neutral " +
                              std::to_string(n));
    }
    store_delta(neutral_.V, expressions[e], e, deltas_);
  }
}

int FaceModel::expression_index(const std::string& name) const {
  const auto it = std::find(names_.begin(), names_.end(), name);
  return it == names_.end() ? -1 : static_cast<int>(it - names_.begin());
}

Vertices FaceModel::delta(std::size_t e) const {
  if (e >= expression_count()) {
    throw InvalidInputError("FaceModel::delta: expression " + std::to_string(e) +
                            " out of range (" + std::to_string(expression_count()) + ")");
  }
  Vertices d(neutral_.V.rows(), 3);
  for (Eigen::Index v = 0; v < d.rows(); ++v) {
    for (int c = 0; c < 3; ++c) d(v, c) = deltas_(3 * v + c, static_cast<Eigen::Index>(e));
  }
  return d;
}

void FaceModel::check_arguments(const Vertices& identity, std::span<const double> weights,
                                const char* function) const {
  if (static_cast<std::size_t>(identity.rows()) != vertex_count()) {
    throw InvalidInputError(std::string(function) + ": identity has " +
                            std::to_string(identity.rows()) + " vertices, the model " +
                            std::to_string(vertex_count()));
  }
  if (weights.size() != expression_count()) {
    throw InvalidInputError(std::string(function) + ": " + std::to_string(weights.size()) +
                            " weights for " + std::to_string(expression_count()) + " expressions");
  }
}

void FaceModel::evaluate(const Vertices& identity, std::span<const double> weights,
                         Vertices& out) const {
  check_arguments(identity, weights, "FaceModel::evaluate");
  out = identity;  // no allocation when out already has the size
  // The flat view of a row-major #V by 3 matrix is the deltas' row order.
  Eigen::Map<Eigen::VectorXd> flat(out.data(), out.size());
  for (std::size_t e = 0; e < weights.size(); ++e) {
    const double w = weights[e];
    if (w == 0.0) continue;
    flat += w * deltas_.col(static_cast<Eigen::Index>(e)).cast<double>();
  }
}

void FaceModel::evaluate_at(const Vertices& identity, std::span<const double> weights,
                            std::span<const int> vertex_indices, Vertices& out) const {
  check_arguments(identity, weights, "FaceModel::evaluate_at");
  const auto count = static_cast<Eigen::Index>(vertex_indices.size());
  if (out.rows() != count) out.resize(count, 3);
  const auto n = static_cast<int>(vertex_count());
  for (Eigen::Index i = 0; i < count; ++i) {
    const int v = vertex_indices[static_cast<std::size_t>(i)];
    if (v < 0 || v >= n) {
      throw InvalidInputError("FaceModel::evaluate_at: vertex index " + std::to_string(v) +
                              " out of range [0, " + std::to_string(n) + ")");
    }
    double p[3] = {identity(v, 0), identity(v, 1), identity(v, 2)};
    for (std::size_t e = 0; e < weights.size(); ++e) {
      const double w = weights[e];
      if (w == 0.0) continue;
      const auto col = static_cast<Eigen::Index>(e);
      for (int c = 0; c < 3; ++c) p[c] += w * static_cast<double>(deltas_(3 * v + c, col));
    }
    for (int c = 0; c < 3; ++c) out(i, c) = p[c];
  }
}

}  // namespace facerelay
