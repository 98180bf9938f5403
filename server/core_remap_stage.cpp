#include "server/core_remap_stage.h"

#include <Eigen/Geometry>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/rig_file.h"
#include "server/shared_rigs.h"

namespace facerelay::server {

namespace {

HeadPose head_pose(const RigidTransform& pose) {
  const Eigen::Quaterniond q(pose.R);
  HeadPose out;
  out.rotation = {static_cast<float>(q.w()), static_cast<float>(q.x()), static_cast<float>(q.y()),
                  static_cast<float>(q.z())};
  out.translation = {static_cast<float>(pose.t.x()), static_cast<float>(pose.t.y()),
                     static_cast<float>(pose.t.z())};
  return out;
}

class CoreRemapStage final : public RemapStage {
 public:
  CoreRemapStage(std::shared_ptr<const SharedRig> shared, const RemapperOptions& options)
      : shared_(std::move(shared)),
        rig_(shared_->compiled->shared_rig()),
        remapper_(shared_->compiled, options),
        neutral_(rig_->marker_count()) {}

  std::size_t vertex_count() const override { return rig_->vertex_count; }
  std::span<const float> rest_positions() const override { return rig_->rest; }
  std::span<const std::string> marker_names() const override { return rig_->marker_names; }
  Units units() const override { return rig_->units; }
  const DrawableMesh* drawable_mesh() const override { return rig_->mesh ? &*rig_->mesh : nullptr; }

  void calibrate(std::span<const float> markers, std::span<const std::uint8_t> validity) override {
    if (markers.size() != 3 * neutral_.size()) {
      throw std::invalid_argument("calibrate: " + std::to_string(markers.size() / 3) +
                                  " markers, the rig has " + std::to_string(neutral_.size()));
    }
    for (std::size_t k = 0; k < neutral_.size(); ++k) {
      neutral_[k] = Eigen::Vector3d(markers[3 * k], markers[3 * k + 1], markers[3 * k + 2]);
    }
    try {
      remapper_.calibrate(neutral_, validity);
    } catch (const InvalidInputError& e) {
      throw std::invalid_argument(e.what());
    }
  }

  FrameOutput apply(std::span<const float> markers, std::span<const std::uint8_t> validity,
                    std::span<float> out_vertices) override {
    const FrameResult r = remapper_.apply(markers, validity, out_vertices);
    return {head_pose(r.head_pose), static_cast<std::size_t>(r.filled)};
  }

  std::span<const float> drive_motions() const override { return remapper_.last_motions(); }

  bool has_curve_drive() const override { return shared_->curves.has_value(); }

  FrameOutput apply_curves(std::span<const float> curves, std::span<float> out_vertices) override {
    if (!shared_->curves) return RemapStage::apply_curves(curves, out_vertices);
    try {
      if (!shared_->curves->frame(curves, weights_, out_vertices))
        throw std::invalid_argument("apply_curves: a curve is not finite");
    } catch (const InvalidInputError& e) {
      throw std::invalid_argument(e.what());
    }
    const Eigen::Isometry3d pose = shared_->curves->head_pose(curves);
    RigidTransform transform;
    transform.R = pose.linear();
    transform.t = pose.translation();
    return {head_pose(transform), 0};
  }

 private:
  std::shared_ptr<const SharedRig> shared_;  ///< read-only, shared by the stages of the file
  std::shared_ptr<const Rig> rig_;
  Remapper remapper_;
  std::vector<Eigen::Vector3d> neutral_;  ///< calibration scratch, #K
  Eigen::VectorXf weights_;               ///< apply_curves' scratch, #examples
};

}  // namespace

std::unique_ptr<RemapStage> load_core_remap_stage(const std::filesystem::path& path,
                                                  SharedRigs& rigs,
                                                  const RemapperOptions& options) {
  return std::make_unique<CoreRemapStage>(rigs.load(path), options);
}

std::unique_ptr<RemapStage> load_core_remap_stage(const std::filesystem::path& path,
                                                  const RemapperOptions& options) {
  SharedRigs rigs;
  return load_core_remap_stage(path, rigs, options);
}

RemapStageFactory core_remap_stage_factory(const RemapperOptions& options,
                                           std::shared_ptr<SharedRigs> rigs) {
  if (!rigs) rigs = std::make_shared<SharedRigs>();
  return [options, rigs](const std::filesystem::path& path) {
    return load_core_remap_stage(path, *rigs, options);
  };
}

}  // namespace facerelay::server

namespace facerelay::server {

std::string core_rig_file_check(std::string_view head) {
  if (head.size() < kRigFileCheckSize) {
    return "shorter than a rig file's " + std::to_string(kRigFileCheckSize) + "-byte header";
  }
  if (head.substr(0, 4) != "FRRG") return "no rig file magic";
  std::uint32_t version = 0;
  for (int i = 3; i >= 0; --i) version = (version << 8) | static_cast<unsigned char>(head[4 + i]);
  if (version < 1 || version > rig_file_version) {
    return "rig file format version " + std::to_string(version) + " is not supported";
  }
  return {};
}

}  // namespace facerelay::server
