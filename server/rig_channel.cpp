#include "server/rig_channel.h"

#include <algorithm>
#include <exception>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/post.hpp>

#include "proto/wire/drive_encoding.h"
#include "proto/wire/vertex_encoding.h"
#include "proto/wire/vertex_frame_framing.h"

namespace facerelay::server {

namespace asio = boost::asio;

namespace {

// Apply times remembered per rig for the p50 / p99 of `RigStats`.
constexpr std::size_t kApplyTimeHistory = 256;

std::uint64_t realtime_ns() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
}

}  // namespace

RigChannel::RigChannel(asio::io_context& io, std::uint32_t id, std::string name,
                       std::string rig_file, std::string origin, std::unique_ptr<RemapStage> stage,
                       RigChannelContext context)
    : id_(id),
      name_(std::move(name)),
      rig_file_(std::move(rig_file)),
      origin_(std::move(origin)),
      stage_(std::move(stage)),
      context_(context),
      strand_(asio::make_strand(io)) {
  markers_.resize(3 * stage_->marker_names().size());
  validity_.resize(stage_->marker_names().size());
  vertices_.resize(3 * stage_->vertex_count());
  header_.set_rig_id(id_);
  header_.set_vertex_count(static_cast<std::uint32_t>(stage_->vertex_count()));
}

bool RigChannel::is_calibrated() const {
  const std::uint32_t calibrated = calibrated_source_.load();
  return calibrated != 0 && calibrated == source_id_.load();
}

void RigChannel::post_frame(std::shared_ptr<const MarkerSample> sample) {
  const RigMailbox::Posted posted = mailbox_.post_frame(std::move(sample));
  if (posted.dropped) {
    frames_skipped_.fetch_add(1, std::memory_order_relaxed);
    context_.bad_input.report(BadInput::kRigOverloaded,
                              "rig " + std::to_string(id_) + " '" + name_ + "': frame " +
                                  std::to_string(posted.dropped->sequence) + " of source " +
                                  std::to_string(posted.dropped->description->source_id) +
                                  " dropped unapplied, the rig is " +
                                  std::to_string(mailbox_.max_frames()) +
                                  " frames behind its source");
  }
  if (posted.schedule_drain) asio::post(strand_, [self = shared_from_this()] { self->drain(); });
}

void RigChannel::post_control(std::function<void()> control) {
  if (mailbox_.post_control(std::move(control)).schedule_drain) {
    asio::post(strand_, [self = shared_from_this()] { self->drain(); });
  }
}

void RigChannel::drain() {
  // At most a mailbox's worth per handler, so that a rig whose frames keep coming does
  // not hold an io thread from the other rigs' and sessions' handlers.
  for (std::size_t n = 0; n < mailbox_.max_frames(); ++n) {
    std::optional<RigMailbox::Item> item = mailbox_.take();
    if (!item) return;
    if (item->frame) {
      process(*item->frame);
    } else {
      item->control();
    }
  }
  asio::post(strand_, [self = shared_from_this()] { self->drain(); });
}

void RigChannel::post_calibrate(std::shared_ptr<const MarkerSample> neutral,
                                std::function<void(std::string error)> done) {
  post_control([this, neutral = std::move(neutral), done = std::move(done)] {
    std::string error = calibrate(*neutral);
    if (done) done(std::move(error));
  });
}

std::string RigChannel::calibrate(const MarkerSample& neutral) {
  try {
    gather(neutral);
    stage_->calibrate(markers_, validity_);
    calibrated_source_.store(neutral.description->source_id);
  } catch (const std::exception& e) {
    return e.what();
  }
  return {};
}

void RigChannel::post_uncalibrate() {
  post_control([this] { calibrated_source_.store(0); });
}

void RigChannel::subscribe(const std::shared_ptr<Subscriber>& subscriber,
                           Subscription subscription) {
  subscription.subscriber = subscriber;
  subscription.identity = subscriber.get();
  subscription.decimation = std::max<std::uint32_t>(subscription.decimation, 1);
  std::lock_guard lock(subscribers_mutex_);
  std::erase_if(subscribers_,
                [&](const Subscription& s) { return s.identity == subscriber.get(); });
  subscribers_.push_back(std::move(subscription));
}

void RigChannel::unsubscribe(const Subscriber* subscriber) {
  std::lock_guard lock(subscribers_mutex_);
  std::erase_if(subscribers_, [&](const Subscription& s) { return s.identity == subscriber; });
}

void RigChannel::unsubscribe_all() {
  std::lock_guard lock(subscribers_mutex_);
  subscribers_.clear();
}

void RigChannel::gather(const MarkerSample& sample) {
  const Description& description = *sample.description;
  if (mapped_description_ != sample.description) {
    const auto rig_names = stage_->marker_names();
    mapping_.assign(rig_names.size(), -1);
    std::size_t absent = 0;
    for (std::size_t i = 0; i < rig_names.size(); ++i) {
      const auto it =
          std::find(description.marker_names.begin(), description.marker_names.end(), rig_names[i]);
      if (it != description.marker_names.end()) {
        mapping_[i] = it - description.marker_names.begin();
      } else {
        ++absent;
      }
    }
    if (absent > 0) {
      spdlog::warn("rig {} '{}': {} of its {} markers are not in source {} revision {}", id_, name_,
                   absent, rig_names.size(), description.source_id, description.revision);
    }
    mapped_description_ = sample.description;
  }
  // Ingest refuses frames without a unit; a neutral restored from an old state directory
  // is in the rig's unit.
  const double scale = description.units ? unit_scale(*description.units, stage_->units()) : 1.0;
  for (std::size_t i = 0; i < mapping_.size(); ++i) {
    const std::ptrdiff_t from = mapping_[i];
    if (from < 0) {
      validity_[i] = 0;
      std::fill_n(&markers_[3 * i], 3, 0.0f);
      continue;
    }
    const auto s = static_cast<std::size_t>(from);
    validity_[i] = sample.validity[s];
    for (std::size_t a = 0; a < 3; ++a) {
      markers_[3 * i + a] = static_cast<float>(double{sample.positions[3 * s + a]} * scale);
    }
  }
}

bool RigChannel::apply(const MarkerSample& sample, bool is_curve_driven, FrameOutput& output) {
  try {
    if (is_curve_driven) {
      output = stage_->apply_curves(sample.curves, vertices_);
    } else {
      output = stage_->apply(markers_, validity_, vertices_);
    }
  } catch (const std::exception& e) {
    context_.bad_input.report(BadInput::kApplyFailed,
                              "rig " + std::to_string(id_) + " '" + name_ + "': frame " +
                                  std::to_string(sample.sequence) + ": " + e.what());
    return false;
  }
  return true;
}

void RigChannel::process(const MarkerSample& sample) {
  const bool is_curve_driven = is_curve_driven_.load();
  // A frame without a face has no curves: a curve-driven rig holds its last frame.
  if (is_curve_driven && sample.curves.empty()) return;
  if (!is_curve_driven && calibrated_source_.load() != sample.description->source_id) {
    return context_.bad_input.report(BadInput::kUncalibrated,
                                     "rig " + std::to_string(id_) + " '" + name_ + "': frame " +
                                         std::to_string(sample.sequence) + " of source " +
                                         std::to_string(sample.description->source_id) +
                                         ", whose actor is not calibrated (send calibrate_actor)");
  }
  if (!is_curve_driven) gather(sample);
  const auto started = std::chrono::steady_clock::now();
  context_.latencies.queue.observe(started - sample.ingest_time);
  FrameOutput output;
  if (!apply(sample, is_curve_driven, output)) return;
  const auto elapsed = std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::steady_clock::now() - started);
  context_.latencies.apply.observe(elapsed);
  remember_apply_time(elapsed);
  ++sequence_;
  last_sequence_.store(sequence_, std::memory_order_relaxed);
  frames_applied_.fetch_add(1, std::memory_order_relaxed);

  {
    std::lock_guard lock(subscribers_mutex_);
    snapshot_.assign(subscribers_.begin(), subscribers_.end());
  }
  std::shared_ptr<const std::string> float32;
  std::shared_ptr<const std::string> delta_int16;
  std::shared_ptr<const std::string> drive;
  for (const Subscription& subscription : snapshot_) {
    if (subscription.decimation > 1 && sequence_ % subscription.decimation != 0) continue;
    const std::shared_ptr<Subscriber> subscriber = subscription.subscriber.lock();
    if (!subscriber) continue;
    std::shared_ptr<const std::string>& bytes =
        subscription.encoding == v1::VERTEX_ENCODING_DELTA_INT16 ? delta_int16
        : subscription.encoding == v1::VERTEX_ENCODING_DRIVE     ? drive
                                                                 : float32;
    if (!bytes) {
      const auto encode_started = std::chrono::steady_clock::now();
      bytes = encode(sample, output, subscription.encoding, is_curve_driven);
      context_.latencies.encode.observe(std::chrono::steady_clock::now() - encode_started);
    }
    subscriber->deliver(id_, bytes);
  }
  snapshot_.clear();
}

std::shared_ptr<const std::string> RigChannel::encode(const MarkerSample& sample,
                                                      const FrameOutput& output,
                                                      v1::VertexEncoding encoding,
                                                      bool is_curve_driven) {
  header_.set_sequence(sequence_);
  header_.set_source_sequence(sample.sequence);
  header_.set_capture_time_ns(sample.capture_time_ns);
  *header_.mutable_timecode() = sample.timecode;
  header_.set_source_time_s(sample.source_time_s);
  v1::Quaternion& rotation = *header_.mutable_head_pose()->mutable_rotation();
  rotation.set_w(output.head_pose.rotation[0]);
  rotation.set_x(output.head_pose.rotation[1]);
  rotation.set_y(output.head_pose.rotation[2]);
  rotation.set_z(output.head_pose.rotation[3]);
  v1::Vector3& translation = *header_.mutable_head_pose()->mutable_translation();
  translation.set_x(output.head_pose.translation[0]);
  translation.set_y(output.head_pose.translation[1]);
  translation.set_z(output.head_pose.translation[2]);
  const std::size_t vertex_count = stage_->vertex_count();
  header_.set_scale(0.0f);
  header_.set_drive(v1::RIG_DRIVE_UNSPECIFIED);
  header_.set_drive_value_count(0);
  header_.set_publish_time_ns(realtime_ns());
  const std::span<const float> drive_values =
      is_curve_driven ? std::span<const float>(sample.curves) : stage_->drive_motions();
  if (encoding == v1::VERTEX_ENCODING_DRIVE && !drive_values.empty()) {
    header_.set_encoding(v1::VERTEX_ENCODING_DRIVE);
    header_.set_drive(is_curve_driven ? v1::RIG_DRIVE_CURVES : v1::RIG_DRIVE_MARKERS);
    header_.set_drive_value_count(static_cast<std::uint32_t>(drive_values.size()));
    std::shared_ptr<std::string> bytes = drive_buffers_.acquire();
    const wire::VertexEnvelopeSlots slots = wire::frame_vertex_envelope(
        header_, wire::drive_payload_size(drive_values.size()), false, *bytes);
    wire::encode_drive_values(drive_values, slots.payload);
    return bytes;
  }
  // A stage that cannot tell its kernel's inputs sends its drive subscribers float32.
  if (encoding == v1::VERTEX_ENCODING_DELTA_INT16) {
    std::shared_ptr<std::string> bytes = delta_int16_buffers_.acquire();
    // The scale is known once the payload is encoded: it goes after it.
    header_.set_encoding(v1::VERTEX_ENCODING_DELTA_INT16);
    const wire::VertexEnvelopeSlots slots = wire::frame_vertex_envelope(
        header_, wire::delta_int16_payload_size(vertex_count), true, *bytes);
    const wire::DeltaInt16Encoding result =
        wire::encode_delta_int16(vertices_, stage_->rest_positions(), slots.payload);
    if (result.is_finite) {
      wire::write_scale(slots.scale, result.scale);
      return bytes;
    }
    // A frame that cannot be quantized (non-finite vertices) goes out as float32.
  }
  header_.set_encoding(v1::VERTEX_ENCODING_FLOAT32);
  std::shared_ptr<std::string> bytes = float32_buffers_.acquire();
  const wire::VertexEnvelopeSlots slots =
      wire::frame_vertex_envelope(header_, wire::float32_payload_size(vertex_count), false, *bytes);
  wire::encode_float32(vertices_, slots.payload);
  return bytes;
}

void RigChannel::remember_apply_time(std::chrono::nanoseconds elapsed) {
  std::lock_guard lock(apply_times_mutex_);
  if (apply_times_ns_.size() < kApplyTimeHistory) {
    apply_times_ns_.push_back(static_cast<std::uint64_t>(elapsed.count()));
  } else {
    apply_times_ns_[apply_times_next_] = static_cast<std::uint64_t>(elapsed.count());
    apply_times_next_ = (apply_times_next_ + 1) % kApplyTimeHistory;
  }
}

v1::RigStats RigChannel::stats() const {
  v1::RigStats stats;
  stats.set_rig_id(id_);
  stats.set_frames_applied(frames_applied());
  stats.set_frames_skipped(frames_skipped());
  std::vector<std::uint64_t> times;
  {
    std::lock_guard lock(apply_times_mutex_);
    times = apply_times_ns_;
  }
  if (!times.empty()) {
    std::sort(times.begin(), times.end());
    stats.set_apply_time_p50_ns(times[times.size() / 2]);
    stats.set_apply_time_p99_ns(times[std::min(times.size() - 1, times.size() * 99 / 100)]);
  }
  return stats;
}

}  // namespace facerelay::server
