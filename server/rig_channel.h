#pragma once
// One registered rig and its strand: the per-frame path after ingest. A frame of the
// rig's source waits in the rig's bounded mailbox (rig_mailbox.h: at most 8 frames, the
// oldest dropped beyond that and counted as BadInput::kRigOverloaded) until the strand
// takes it; there the rig gathers its markers from the
// sample (by name, converted into the rig's unit), applies its `RemapStage`, encodes the
// vertices once per encoding its subscribers asked for, straight into the final framed
// wire bytes (proto/wire/vertex_frame_framing.h) of a buffer reused from its pool
// (frame_buffer_pool.h), and hands the same immutable buffer to every subscriber of that
// encoding (VERTEX_ENCODING_DRIVE: the stage's kernel inputs, its key-point motions or
// the sample's curves, instead of the vertices). The subscriber list is snapshotted under a lock
// and delivered to after releasing it.
//
// Calibration: the rig is calibrated on the neutral of the actor behind its bound source
// (actor_neutrals.h); `calibrate` runs on the strand, in order with the frames (it goes
// through the same mailbox and is never dropped). A frame is
// applied only when the rig holds a neutral of the frame's source; otherwise it is
// counted as BadInput::kUncalibrated and dropped.
//
// Curves (RIG_DRIVE_CURVES, set_curve_driven): a rig whose stage has a curve drive may be
// driven by the blendshape curves its source's samples carry (MarkerSample::curves, a Live
// Link Face source's) instead of their markers: no gathering, no calibration; a sample
// without curves (a frame without a face) gives no vertex frame.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/strand.hpp>

#include "core/units.h"
#include "proto/facerelay.pb.h"
#include "server/bad_input.h"
#include "server/frame_buffer_pool.h"
#include "server/marker_sample.h"
#include "server/metrics.h"
#include "server/remap_stage.h"
#include "server/rig_mailbox.h"
#include "server/subscriber.h"

namespace facerelay::server {

/// The per-frame latency histograms every rig adds to.
struct StageLatencies {
  LatencyHistogram queue;   ///< ingest to apply start
  LatencyHistogram apply;   ///< RemapStage::apply
  LatencyHistogram encode;  ///< one encoding of one vertex frame
  LatencyHistogram write;   ///< handed to a subscriber to written to its socket
};

/// What RigChannel shares with the rest of the daemon.
struct RigChannelContext {
  BadInputCounters& bad_input;
  StageLatencies& latencies;
};

/// One subscription of one subscriber to one rig.
struct Subscription {
  std::weak_ptr<Subscriber> subscriber;
  const Subscriber* identity = nullptr;                       ///< the subscriber, for unsubscribe
  v1::VertexEncoding encoding = v1::VERTEX_ENCODING_FLOAT32;  ///< FLOAT32, DELTA_INT16 or DRIVE
  std::uint32_t decimation = 1;                               ///< every n-th frame, >= 1
};

class RigChannel : public std::enable_shared_from_this<RigChannel> {
 public:
  /// \param origin where the rig file came from (a path, or "upload"), for the registry
  RigChannel(boost::asio::io_context& io, std::uint32_t id, std::string name, std::string rig_file,
             std::string origin, std::unique_ptr<RemapStage> stage, RigChannelContext context);

  std::uint32_t id() const { return id_; }
  const std::string& name() const { return name_; }
  /// The rig file's name in the state directory, and where it was registered from.
  const std::string& rig_file() const { return rig_file_; }
  const std::string& origin() const { return origin_; }
  std::size_t vertex_count() const { return stage_->vertex_count(); }
  Units units() const { return stage_->units(); }
  std::span<const float> rest_positions() const { return stage_->rest_positions(); }
  /// The rig file's bytes as registered (get_rig_file), null when not kept. Set once,
  /// before the rig is added to the registry.
  const std::shared_ptr<const std::string>& rig_file_bytes() const { return rig_file_bytes_; }
  void set_rig_file_bytes(std::shared_ptr<const std::string> bytes) {
    rig_file_bytes_ = std::move(bytes);
  }
  /// The rig's drawable mesh, null when its rig file has none (RemapStage::drawable_mesh).
  const DrawableMesh* drawable_mesh() const { return stage_->drawable_mesh(); }

  /// The bound source, 0 for none. Thread-safe.
  std::uint32_t source_id() const { return source_id_.load(); }
  void bind(std::uint32_t source_id) { source_id_.store(source_id); }
  /// Whether the stage can be driven by curves (RemapStage::has_curve_drive).
  bool has_curve_drive() const { return stage_->has_curve_drive(); }
  /// Drive by the samples' curves (true) or their markers (false, the default); true only
  /// when has_curve_drive(). Thread-safe; takes effect from the next frame applied.
  void set_curve_driven(bool is_curve_driven) {
    is_curve_driven_.store(is_curve_driven && has_curve_drive());
  }
  bool is_curve_driven() const { return is_curve_driven_.load(); }
  /// True once the rig holds a neutral of its bound source. Thread-safe.
  bool is_calibrated() const;

  /// Queues `sample` for the strand (gather, apply, encode, fan out); when the rig already
  /// has its mailbox's maximum of frames waiting, the oldest of them is dropped.
  void post_frame(std::shared_ptr<const MarkerSample> sample);

  /// Calibrates on `neutral` now: only before the daemon runs (restoring its state
  /// directory) or on the strand. \return empty on success, else the stage's reason.
  std::string calibrate(const MarkerSample& neutral);
  /// Posts a calibration on `neutral` to the strand; `done` is called there with an
  /// empty string on success, else the stage's reason (the earlier neutral then stays).
  void post_calibrate(std::shared_ptr<const MarkerSample> neutral,
                      std::function<void(std::string error)> done);
  /// Posts forgetting the neutral (a rebinding to a source without one).
  void post_uncalibrate();

  /// Adds or replaces `subscriber`'s subscription. Thread-safe.
  void subscribe(const std::shared_ptr<Subscriber>& subscriber, Subscription subscription);
  /// Removes `subscriber`'s subscription, if any. Thread-safe.
  void unsubscribe(const Subscriber* subscriber);
  /// Removes every subscription (the rig is unregistered). Thread-safe.
  void unsubscribe_all();

  std::uint64_t frames_applied() const { return frames_applied_.load(std::memory_order_relaxed); }
  /// The sequence of the newest frame produced (0 before the first). Thread-safe.
  std::uint64_t last_sequence() const { return last_sequence_.load(std::memory_order_relaxed); }
  /// Makes the next frame's sequence `sequence + 1`: a rig taken over from another node
  /// continues from there (cluster_node.h). Only before the rig is added to the registry.
  void set_last_sequence(std::uint64_t sequence) {
    sequence_ = sequence;
    last_sequence_.store(sequence, std::memory_order_relaxed);
  }
  /// Frames dropped unapplied because the rig was behind (its mailbox full).
  std::uint64_t frames_skipped() const { return frames_skipped_.load(std::memory_order_relaxed); }
  /// frames applied and the apply time p50 / p99 of the last 256 frames. Thread-safe.
  v1::RigStats stats() const;

 private:
  void post_control(std::function<void()> control);
  void drain();
  void process(const MarkerSample& sample);
  // Applies the stage to `sample`: its markers, or its curves when curve driven. False
  // (counted) when the stage failed; no frame is then sent.
  bool apply(const MarkerSample& sample, bool is_curve_driven, FrameOutput& output);
  void gather(const MarkerSample& sample);
  std::shared_ptr<const std::string> encode(const MarkerSample& sample, const FrameOutput& output,
                                            v1::VertexEncoding encoding, bool is_curve_driven);
  void remember_apply_time(std::chrono::nanoseconds elapsed);

  const std::uint32_t id_;
  const std::string name_;
  const std::string rig_file_;
  const std::string origin_;
  const std::unique_ptr<RemapStage> stage_;
  std::shared_ptr<const std::string> rig_file_bytes_;
  RigChannelContext context_;
  boost::asio::strand<boost::asio::io_context::executor_type> strand_;

  std::atomic<std::uint32_t> source_id_{0};
  std::atomic<bool> is_curve_driven_{false};
  std::atomic<std::uint32_t> calibrated_source_{0};  // 0: no neutral
  std::atomic<std::uint64_t> frames_applied_{0};
  std::atomic<std::uint64_t> frames_skipped_{0};
  std::atomic<std::uint64_t> last_sequence_{0};  // sequence_, for other threads
  RigMailbox mailbox_{RigMailbox::kDefaultMaxFrames};

  // Only on strand_.
  std::uint64_t sequence_ = 0;
  std::vector<float> markers_;
  std::vector<std::uint8_t> validity_;
  std::vector<float> vertices_;
  std::shared_ptr<const Description> mapped_description_;
  std::vector<std::ptrdiff_t> mapping_;  // rig marker -> source marker, -1 when absent
  v1::VertexFrame header_;
  std::vector<Subscription> snapshot_;
  FrameBufferPool float32_buffers_;
  FrameBufferPool delta_int16_buffers_;
  FrameBufferPool drive_buffers_;

  mutable std::mutex subscribers_mutex_;
  std::vector<Subscription> subscribers_;

  mutable std::mutex apply_times_mutex_;
  std::vector<std::uint64_t> apply_times_ns_;
  std::size_t apply_times_next_ = 0;
};

}  // namespace facerelay::server
