#include "core/face_kit.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <string>
#include <utility>

#include "core/errors.h"
#include "core/live_link_csv.h"

namespace facerelay {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Independent random streams of one seed, so that e.g. turning dropouts on leaves the
/// noise unchanged.
enum class Stream : std::uint64_t { Noise = 1, Dropout = 2, HeadPath = 3 };

std::mt19937_64 random_stream(std::uint64_t seed, Stream stream) {
  std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32),
                    static_cast<std::uint32_t>(stream)};
  return std::mt19937_64(seq);
}

/// The timecode `seconds` after midnight, counted on `base_rate` frames per second.
Timecode timecode_at(double seconds, int base_rate) {
  seconds = std::fmod(seconds, 86400.0);
  if (seconds < 0.0) seconds += 86400.0;
  Timecode tc;
  tc.base_rate = base_rate;
  tc.hours = static_cast<int>(seconds / 3600.0);
  seconds -= tc.hours * 3600.0;
  tc.minutes = static_cast<int>(seconds / 60.0);
  seconds -= tc.minutes * 60.0;
  tc.seconds = static_cast<int>(seconds);
  const double frames = (seconds - tc.seconds) * base_rate;
  tc.frames = std::min(static_cast<int>(frames), base_rate - 1);
  tc.subframe = std::clamp(frames - tc.frames, 0.0, std::nextafter(1.0, 0.0));
  return tc;
}

/// R = Ry(yaw) · Rx(pitch) · Rz(roll).
Eigen::Matrix3d head_rotation(double yaw, double pitch, double roll) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

/// The rigid motion that turns by R about `pivot` and then moves by d.
Eigen::Isometry3d pose_about(const Eigen::Matrix3d& R, const Eigen::Vector3d& pivot,
                             const Eigen::Vector3d& d) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = R;
  pose.translation() = pivot - R * pivot + d;
  return pose;
}

/// One degree of freedom of the synthetic path: Σ_k a_k sin(2π f_k t + φ_k), Σ a_k = 1.
struct SinePath {
  std::array<double, 3> amplitude{};
  std::array<double, 3> frequency_hz{};
  std::array<double, 3> phase{};

  explicit SinePath(std::mt19937_64& rng) {
    std::uniform_real_distribution<double> share(0.2, 1.0);
    std::uniform_real_distribution<double> frequency(0.05, 0.5);
    std::uniform_real_distribution<double> angle(0.0, 2.0 * std::numbers::pi);
    double total = 0.0;
    for (int k = 0; k < 3; ++k) {
      amplitude[k] = share(rng);
      frequency_hz[k] = frequency(rng);
      phase[k] = angle(rng);
      total += amplitude[k];
    }
    for (auto& a : amplitude) a /= total;
  }
  double operator()(double t) const {
    double value = 0.0;
    for (int k = 0; k < 3; ++k) {
      value += amplitude[k] * std::sin(2.0 * std::numbers::pi * frequency_hz[k] * t + phase[k]);
    }
    return value;
  }
};

void check_options(const SynthOptions& o) {
  auto fail = [](const std::string& what, double value) {
    throw InvalidInputError("synth: " + what + ", got " + std::to_string(value));
  };
  if (!(o.noise_mm >= 0.0)) fail("noise σ must be non-negative", o.noise_mm);
  if (!(o.head_translation_mm >= 0.0))
    fail("head translation bound must be non-negative", o.head_translation_mm);
  if (!(o.head_rotation_deg >= 0.0))
    fail("head rotation bound must be non-negative", o.head_rotation_deg);
  if (!(o.dropout_rate >= 0.0 && o.dropout_rate < 1.0))
    fail("dropout rate must be in [0, 1)", o.dropout_rate);
  if (!(o.dropout_burst_frames >= 1.0))
    fail("dropout burst must be at least 1 frame", o.dropout_burst_frames);
  // A chain whose bursts last b frames on average can drop at most b / (b + 1) of the
  // samples (a new burst starting the frame after every burst).
  const double most = o.dropout_burst_frames / (o.dropout_burst_frames + 1.0);
  if (o.dropout_rate > most) {
    fail("dropout rate above " + std::to_string(most) + " cannot be reached with bursts of " +
             std::to_string(o.dropout_burst_frames) + " frames",
         o.dropout_rate);
  }
  if (!(o.rate_hz >= 0.0) || !std::isfinite(o.rate_hz))
    fail("output rate must be non-negative", o.rate_hz);
}

/// Head poses of the take's HeadYaw, HeadPitch, HeadRoll channels (identity at lost frames).
std::vector<Eigen::Isometry3d> take_head_path(const Take& take, const Eigen::Vector3d& pivot) {
  const int yaw = take.channel_index("HeadYaw");
  const int pitch = take.channel_index("HeadPitch");
  const int roll = take.channel_index("HeadRoll");
  if (yaw < 0 || pitch < 0 || roll < 0) {
    throw InvalidInputError(
        "synth: head motion 'take' needs the HeadYaw, HeadPitch and HeadRoll channels, the "
        "take lacks " +
        std::string(yaw < 0     ? "HeadYaw"
                    : pitch < 0 ? "HeadPitch"
                                : "HeadRoll"));
  }
  std::vector<Eigen::Isometry3d> poses(take.frame_count(), Eigen::Isometry3d::Identity());
  for (std::size_t f = 0; f < take.frame_count(); ++f) {
    const double a = take.channel(f, static_cast<std::size_t>(yaw));
    const double b = take.channel(f, static_cast<std::size_t>(pitch));
    const double c = take.channel(f, static_cast<std::size_t>(roll));
    if (take.frame_valid[f] == 0 || !std::isfinite(a) || !std::isfinite(b) || !std::isfinite(c))
      continue;
    poses[f] = head_pose(a, b, c, pivot);
  }
  return poses;
}

/// The centre of the bounding box of a vertex set.
Eigen::Vector3d box_centre(const Vertices& V) {
  return 0.5 * (V.colwise().minCoeff() + V.colwise().maxCoeff()).transpose();
}

/// Per-marker dropout chains: a kept marker starts a burst with probability `start_`,
/// a dropped one recovers with probability `recover_` = 1 / mean burst; the stationary
/// dropped fraction start / (start + recover) is the requested rate.
class DropoutChains {
 public:
  DropoutChains(std::size_t markers, const SynthOptions& o)
      : rng_(random_stream(o.seed, Stream::Dropout)),
        rate_(o.dropout_rate),
        recover_(1.0 / o.dropout_burst_frames),
        start_(o.dropout_rate * recover_ / (1.0 - o.dropout_rate)),
        dropped_(markers, 0) {}

  bool is_active() const { return rate_ > 0.0; }

  /// Advances marker m by one frame; returns whether it is dropped and whether a burst
  /// started at this frame.
  std::pair<bool, bool> step(std::size_t m, bool is_first_frame) {
    const double u = uniform_(rng_);
    const bool was = dropped_[m] != 0;
    const bool now = is_first_frame ? u < rate_ : (was ? u >= recover_ : u < start_);
    dropped_[m] = now ? 1 : 0;
    return {now, now && (is_first_frame || !was)};
  }

 private:
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  double rate_;
  double recover_;
  double start_;
  std::vector<std::uint8_t> dropped_;
};

}  // namespace

ExpressionTrack expression_track(const Take& live_link, const FaceModel& model) {
  live_link.check();
  struct Drive {
    std::size_t channel;
    std::size_t expression;
  };
  std::vector<Drive> drives;
  for (const auto& d : arkit_to_ict()) {
    const int e = model.expression_index(d.expression);
    if (e < 0) {
      throw InvalidInputError("expression_track: the model has no expression '" + d.expression +
                              "' (driven by " + d.arkit + ")");
    }
    const int c = live_link.channel_index(d.arkit);
    if (c >= 0) drives.push_back({static_cast<std::size_t>(c), static_cast<std::size_t>(e)});
  }
  if (drives.empty()) {
    throw InvalidInputError(
        "expression_track: the take has none of the ARKit blendshape channels (is it a Live "
        "Link Face take?)");
  }
  const std::size_t n = live_link.frame_count();
  const std::size_t E = model.expression_count();
  ExpressionTrack track;
  track.rate_hz = live_link.rate_hz;
  track.expression_names = model.expression_names();
  track.timestamps_s = live_link.timestamps_s;
  track.frame_valid.assign(n, 1);
  track.weights.assign(n * E, 0.0);
  for (std::size_t f = 0; f < n; ++f) {
    double* w = track.weights.data() + f * E;
    bool is_lost = live_link.frame_valid[f] == 0;
    for (const auto& d : drives) {
      if (is_lost) break;
      const double value = live_link.channel(f, d.channel);
      if (!std::isfinite(value)) {
        is_lost = true;
        break;
      }
      w[d.expression] += value;
    }
    if (is_lost) {
      track.frame_valid[f] = 0;
      std::fill(w, w + E, 0.0);
    }
  }
  return track;
}

Take resample_channels(const Take& take, double rate_hz) {
  take.check();
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz)) {
    throw InvalidInputError("resample_channels: rate must be positive, got " +
                            std::to_string(rate_hz));
  }
  const std::size_t n = take.frame_count();
  if (n == 0) throw InvalidInputError("resample_channels: the take has no frames");
  const auto& ts = take.timestamps_s;
  for (std::size_t f = 1; f < n; ++f) {
    if (!(ts[f] > ts[f - 1])) {
      throw InvalidInputError("resample_channels: timestamps do not increase at frame " +
                              std::to_string(f) + " (" + std::to_string(ts[f - 1]) + " then " +
                              std::to_string(ts[f]) + " s)");
    }
  }
  const std::size_t C = take.channel_count();
  const double t0 = ts.front();
  // A small tolerance keeps the last frame when the span is a whole number of steps.
  const auto count = static_cast<std::size_t>(std::floor((ts.back() - t0) * rate_hz + 1e-6)) + 1;

  Take out;
  out.rate_hz = rate_hz;
  out.units = take.units;
  out.channel_names = take.channel_names;
  out.timestamps_s.resize(count);
  out.timecodes.assign(count, std::nullopt);
  out.frame_valid.assign(count, 1);
  out.channels.assign(count * C, kNaN);
  const std::optional<Timecode>& first_timecode = take.timecodes.front();

  std::size_t j = 0;  // ts[j] <= t < ts[j + 1]
  for (std::size_t k = 0; k < count; ++k) {
    const double t = t0 + static_cast<double>(k) / rate_hz;
    while (j + 1 < n && ts[j + 1] <= t) ++j;
    const double alpha = j + 1 < n ? std::max(0.0, (t - ts[j]) / (ts[j + 1] - ts[j])) : 0.0;
    out.timestamps_s[k] = t;
    if (first_timecode) {
      out.timecodes[k] =
          timecode_at(first_timecode->seconds_of_day() + (t - t0), first_timecode->base_rate);
    }
    const bool is_valid =
        take.frame_valid[j] != 0 && (alpha == 0.0 || take.frame_valid[j + 1] != 0);
    if (!is_valid) {
      out.frame_valid[k] = 0;
      continue;
    }
    for (std::size_t c = 0; c < C; ++c) {
      const double a = take.channel(j, c);
      out.channels[k * C + c] =
          alpha == 0.0 ? a : (1.0 - alpha) * a + alpha * take.channel(j + 1, c);
    }
  }
  return out;
}

std::vector<Eigen::Isometry3d> synthetic_head_path(std::span<const double> times_s,
                                                   const Eigen::Vector3d& pivot,
                                                   const SynthOptions& options) {
  std::mt19937_64 rng = random_stream(options.seed, Stream::HeadPath);
  std::vector<SinePath> dof;  // x, y, z, yaw, pitch, roll
  for (int i = 0; i < 6; ++i) dof.emplace_back(rng);
  const double translation_cm =
      options.head_translation_mm / millimetres_per_unit(Units::Centimetres);
  const double rotation_rad = options.head_rotation_deg * std::numbers::pi / 180.0;
  std::vector<Eigen::Isometry3d> poses;
  poses.reserve(times_s.size());
  for (const double t : times_s) {
    const Eigen::Vector3d d(translation_cm * dof[0](t), translation_cm * dof[1](t),
                            translation_cm * dof[2](t));
    const Eigen::Matrix3d R =
        head_rotation(rotation_rad * dof[3](t), rotation_rad * dof[4](t), rotation_rad * dof[5](t));
    poses.push_back(pose_about(R, pivot, d));
  }
  return poses;
}

SynthResult synth(const FaceModel& model, const MarkerLayout& layout, const Vertices& actor,
                  const Take& live_link, const SynthOptions& options) {
  check_options(options);
  layout.check(model.vertex_count());
  if (static_cast<std::size_t>(actor.rows()) != model.vertex_count()) {
    throw InvalidInputError("synth: the actor has " + std::to_string(actor.rows()) +
                            " vertices, the model " + std::to_string(model.vertex_count()));
  }
  std::optional<Take> resampled;
  if (options.rate_hz > 0.0) resampled = resample_channels(live_link, options.rate_hz);
  const Take& source = resampled ? *resampled : live_link;

  SynthResult result;
  result.expressions = expression_track(source, model);
  result.pivot = head_pivot(actor);
  const ExpressionTrack& track = result.expressions;
  const std::size_t F = track.frame_count();
  const std::size_t M = layout.markers.size();

  switch (options.head_motion) {
    case HeadMotion::None:
      result.head_poses.assign(F, Eigen::Isometry3d::Identity());
      break;
    case HeadMotion::Take:
      result.head_poses = take_head_path(source, result.pivot);
      break;
    case HeadMotion::Synthetic:
      result.head_poses = synthetic_head_path(track.timestamps_s, result.pivot, options);
      break;
  }

  Take& take = result.markers;
  take.rate_hz = source.rate_hz;
  take.units = Units::Centimetres;
  take.marker_names.reserve(M);
  std::vector<int> vertices;
  vertices.reserve(M);
  for (const auto& marker : layout.markers) {
    take.marker_names.push_back(marker.name);
    vertices.push_back(marker.vertex);
  }
  take.timestamps_s = track.timestamps_s;
  take.timecodes = source.timecodes;
  take.frame_valid = track.frame_valid;
  take.positions.assign(F * M, Eigen::Vector3d::Constant(kNaN));
  take.valid.assign(F * M, 0);

  std::mt19937_64 noise_rng = random_stream(options.seed, Stream::Noise);
  const double sigma_cm = options.noise_mm / millimetres_per_unit(Units::Centimetres);
  std::normal_distribution<double> noise(0.0, sigma_cm > 0.0 ? sigma_cm : 1.0);
  DropoutChains chains(M, options);

  Vertices rest(static_cast<Eigen::Index>(M), 3);  // actor + Σ w Δ at the markers
  for (std::size_t f = 0; f < F; ++f) {
    const bool is_lost = track.frame_valid[f] == 0;
    if (is_lost) {
      ++result.lost_frames;
    } else {
      model.evaluate_at(actor, track.frame(f), vertices, rest);
    }
    for (std::size_t m = 0; m < M; ++m) {
      // Every stream advances on every sample, so each is independent of the others
      // and of the lost frames.
      Eigen::Vector3d jitter = Eigen::Vector3d::Zero();
      if (sigma_cm > 0.0)
        jitter = Eigen::Vector3d(noise(noise_rng), noise(noise_rng), noise(noise_rng));
      bool is_dropped = false;
      if (chains.is_active()) {
        const auto [dropped, started] = chains.step(m, f == 0);
        is_dropped = dropped;
        if (!is_lost && started) ++result.dropout_bursts;
      }
      if (is_lost) continue;
      if (is_dropped) {
        ++result.dropouts;
        continue;
      }
      const Eigen::Vector3d p = rest.row(static_cast<Eigen::Index>(m)).transpose();
      take.positions[f * M + m] = result.head_poses[f] * p + jitter;
      take.valid[f * M + m] = 1;
    }
  }
  take.check();
  return result;
}

Eigen::Vector3d head_pivot(const Vertices& actor) { return box_centre(actor); }

Eigen::Isometry3d head_pose(double yaw, double pitch, double roll, const Eigen::Vector3d& pivot) {
  return pose_about(head_rotation(yaw, pitch, roll), pivot, Eigen::Vector3d::Zero());
}

Vertices scaled_identity(const Vertices& identity, const Eigen::Vector3d& scale) {
  for (int c = 0; c < 3; ++c) {
    if (!(scale[c] > 0.0) || !std::isfinite(scale[c])) {
      throw InvalidInputError("scaled_identity: scale factor " + std::to_string(c) +
                              " must be positive and finite, got " + std::to_string(scale[c]));
    }
  }
  if (identity.rows() == 0) throw InvalidInputError("scaled_identity: the identity is empty");
  const Eigen::RowVector3d centre = box_centre(identity).transpose();
  const Eigen::RowVector3d a = scale.transpose();
  Vertices out(identity.rows(), 3);
  for (Eigen::Index v = 0; v < identity.rows(); ++v)
    out.row(v) = centre + (identity.row(v) - centre).cwiseProduct(a);
  return out;
}

GroundTruth::GroundTruth(const FaceModel& model, Vertices target, ExpressionTrack track,
                         const Eigen::Vector3d& motion_scale)
    : model_(&model),
      target_(std::move(target)),
      track_(std::move(track)),
      motion_scale_(motion_scale) {
  if (!motion_scale_.allFinite()) {
    throw InvalidInputError("GroundTruth: the motion scale (" + std::to_string(motion_scale_[0]) +
                            ", " + std::to_string(motion_scale_[1]) + ", " +
                            std::to_string(motion_scale_[2]) + ") is not finite");
  }
  if (static_cast<std::size_t>(target_.rows()) != model.vertex_count()) {
    throw InvalidInputError("GroundTruth: the target has " + std::to_string(target_.rows()) +
                            " vertices, the model " + std::to_string(model.vertex_count()));
  }
  if (track_.expression_names != model.expression_names()) {
    throw InvalidInputError(
        "GroundTruth: the track's " + std::to_string(track_.expression_count()) +
        " expressions are not the model's " + std::to_string(model.expression_count()));
  }
  if (track_.weights.size() != track_.frame_count() * track_.expression_count() ||
      track_.frame_valid.size() != track_.frame_count()) {
    throw InvalidInputError("GroundTruth: the track's weights or validity do not match its " +
                            std::to_string(track_.frame_count()) + " frames");
  }
}

std::span<const double> GroundTruth::weights(std::size_t f, const char* function) const {
  if (f >= frame_count()) {
    throw InvalidInputError(std::string(function) + ": frame " + std::to_string(f) +
                            " out of range (" + std::to_string(frame_count()) + " frames)");
  }
  return track_.frame(f);
}

template <typename VertexOf>
void GroundTruth::scale_motion(Vertices& out, VertexOf vertex) const {
  if (motion_scale_ == Eigen::Vector3d::Ones()) return;
  const Eigen::RowVector3d a = motion_scale_.transpose();
  for (Eigen::Index i = 0; i < out.rows(); ++i) {
    const Eigen::Index v = vertex(i);
    out.row(i) = target_.row(v) + (out.row(i) - target_.row(v)).cwiseProduct(a);
  }
}

bool GroundTruth::frame(std::size_t f, Vertices& out) const {
  model_->evaluate(target_, weights(f, "GroundTruth::frame"), out);
  scale_motion(out, [](Eigen::Index i) { return i; });
  return is_valid(f);
}

bool GroundTruth::frame_at(std::size_t f, std::span<const int> vertex_indices,
                           Vertices& out) const {
  model_->evaluate_at(target_, weights(f, "GroundTruth::frame_at"), vertex_indices, out);
  scale_motion(out, [&](Eigen::Index i) {
    return static_cast<Eigen::Index>(vertex_indices[static_cast<std::size_t>(i)]);
  });
  return is_valid(f);
}

}  // namespace facerelay
