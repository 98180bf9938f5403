#include "server/live_link_face_listener.h"

#include <algorithm>
#include <cmath>
#include <ctime>
#include <stdexcept>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/asio/post.hpp>

#include "proto/wire/marker_packing.h"

namespace facerelay::server {

namespace asio = boost::asio;
using boost::asio::ip::udp;
using boost::system::error_code;
using Clock = std::chrono::steady_clock;

namespace {

constexpr std::uint32_t kSubframes = 1000;

std::uint64_t realtime_ns() {
  timespec t{};
  ::clock_gettime(CLOCK_REALTIME, &t);
  return static_cast<std::uint64_t>(t.tv_sec) * 1'000'000'000u +
         static_cast<std::uint64_t>(t.tv_nsec);
}

/// The frame time as a timecode: frame_number frames at numerator / denominator per
/// second (rounded to whole frames per second) since midnight.
v1::Timecode timecode_of(const wire::LiveLinkFacePacket& p) {
  const double rate = static_cast<double>(p.rate_numerator) / p.rate_denominator;
  const auto fps = std::max<std::int64_t>(1, std::llround(rate));
  const std::int64_t n = std::max<std::int64_t>(0, p.frame_number);
  v1::Timecode tc;
  tc.set_frame_rate(static_cast<std::uint32_t>(fps));
  tc.set_frames(static_cast<std::uint32_t>(n % fps));
  const std::int64_t seconds = n / fps;
  tc.set_seconds(static_cast<std::uint32_t>(seconds % 60));
  tc.set_minutes(static_cast<std::uint32_t>((seconds / 60) % 60));
  tc.set_hours(static_cast<std::uint32_t>((seconds / 3600) % 24));
  const double sub = std::clamp(std::round(static_cast<double>(p.subframe) * kSubframes), 0.0,
                                static_cast<double>(kSubframes - 1));
  tc.set_subframe(static_cast<std::uint32_t>(sub));
  tc.set_subframes_per_frame(kSubframes);
  return tc;
}

BadInput reason_of(wire::LiveLinkFaceStatus status) {
  switch (status) {
    case wire::LiveLinkFaceStatus::kShort:
      return BadInput::kLiveLinkFaceShort;
    case wire::LiveLinkFaceStatus::kWrongVersion:
      return BadInput::kLiveLinkFaceWrongVersion;
    case wire::LiveLinkFaceStatus::kWrongCount:
      return BadInput::kLiveLinkFaceWrongCount;
    case wire::LiveLinkFaceStatus::kNonFinite:
      return BadInput::kLiveLinkFaceNonFinite;
    case wire::LiveLinkFaceStatus::kTruncated:
    case wire::LiveLinkFaceStatus::kOk:
      break;
  }
  return BadInput::kLiveLinkFaceTruncated;
}

std::string labels_of(const LiveLinkFaceDevice& d) {
  return MetricsText::label("source_id", std::to_string(d.source_id)) + "," +
         MetricsText::label("subject", d.subject_name);
}

}  // namespace

LiveLinkFaceListener::LiveLinkFaceListener(asio::io_context& io, const udp::endpoint& endpoint,
                                           std::shared_ptr<const CurveMarkers> markers,
                                           Ingest& ingest, BadInputCounters& bad_input,
                                           LiveLinkFaceOptions options)
    : markers_(std::move(markers)),
      ingest_(ingest),
      bad_input_(bad_input),
      options_(options),
      strand_(asio::make_strand(io)),
      socket_(strand_),
      stale_timer_(strand_),
      // One byte more than the largest datagram, so that a longer one reads as such.
      buffer_(wire::kLiveLinkFaceMaxBytes + 1),
      slots_(std::max<std::size_t>(options.max_devices, 1)) {
  if (!markers_ || markers_->curve_count() != wire::kLiveLinkFaceCurveCount) {
    throw std::invalid_argument("LiveLinkFaceListener: the face kit's markers must take the " +
                                std::to_string(wire::kLiveLinkFaceCurveCount) + " curves");
  }
  socket_.open(endpoint.protocol());
  socket_.bind(endpoint);
  port_ = socket_.local_endpoint().port();
  curves_.resize(wire::kLiveLinkFaceCurveCount);
  validity_.assign(markers_->marker_count(), 1);
  for (std::size_t i = 0; i < slots_.size(); ++i)
    slots_[i].device.source_id = options_.first_source_id + static_cast<std::uint32_t>(i);
}

void LiveLinkFaceListener::start() {
  asio::post(strand_, [this] {
    if (is_stopping_) return;
    do_receive();
    do_check_stale();
  });
}

void LiveLinkFaceListener::stop() {
  asio::post(strand_, [this] {
    if (is_stopping_) return;
    is_stopping_ = true;
    error_code ignored;
    socket_.close(ignored);
    stale_timer_.cancel();
  });
}

void LiveLinkFaceListener::do_receive() {
  socket_.async_receive_from(asio::buffer(buffer_), sender_,
                             asio::bind_executor(strand_, [this](error_code ec, std::size_t n) {
                               if (ec == asio::error::operation_aborted || is_stopping_) return;
                               if (ec) {
                                 spdlog::warn("live link face: UDP receive: {}", ec.message());
                               } else {
                                 on_datagram(n, Clock::now(), realtime_ns());
                               }
                               do_receive();
                             }));
}

void LiveLinkFaceListener::do_check_stale() {
  // Four checks per timeout: a device is marked stale within 1.25 timeouts of silence.
  stale_timer_.expires_after(std::max(options_.timeout / 4, std::chrono::milliseconds(5)));
  stale_timer_.async_wait(asio::bind_executor(strand_, [this](error_code ec) {
    if (ec || is_stopping_) return;
    const Clock::time_point now = Clock::now();
    {
      std::lock_guard lock(mutex_);
      for (Slot& slot : slots_) {
        if (!slot.is_used || slot.device.is_stale || now - slot.last_heard < options_.timeout)
          continue;
        slot.device.is_stale = true;
        ++slot.device.stale_count;
        spdlog::info("live link face: source {} '{}' (device {}) is stale: no datagram for {} ms",
                     slot.device.source_id, slot.device.subject_name, slot.device.device_id,
                     options_.timeout.count());
      }
    }
    do_check_stale();
  }));
}

LiveLinkFaceListener::Slot* LiveLinkFaceListener::slot_of(const std::string& device_id,
                                                          Clock::time_point now) {
  Slot* free = nullptr;
  Slot* stalest = nullptr;
  for (Slot& slot : slots_) {
    if (slot.is_used && slot.device.device_id == device_id) return &slot;
    if (!slot.is_used) {
      if (!free) free = &slot;
    } else if (slot.device.is_stale && (!stalest || slot.last_heard < stalest->last_heard)) {
      stalest = &slot;
    }
  }
  Slot* taken = free ? free : stalest;
  if (!taken) return nullptr;
  if (taken->is_used) {
    spdlog::info("live link face: source {} passes from stale device {} to device {}",
                 taken->device.source_id, taken->device.device_id, device_id);
  }
  // The source id, its revision and its sequence stay with the slot, so that ingest sees
  // one source whose description changed and whose frames go on counting.
  taken->is_used = true;
  taken->is_described = false;
  taken->device.device_id = device_id;
  taken->device.is_stale = false;
  taken->last_heard = now;
  return taken;
}

void LiveLinkFaceListener::describe(const Slot& slot, double rate_hz) {
  v1::StreamDescription description;
  description.set_source_id(slot.device.source_id);
  description.set_revision(slot.device.revision);
  description.set_source_name(slot.device.subject_name);
  for (const std::string& name : markers_->marker_names()) description.add_marker_names(name);
  description.set_unit(v1::LENGTH_UNIT_CENTIMETER);  // the face kit's unit
  description.set_frame_rate_hz(rate_hz);
  ingest_.description(description);
}

void LiveLinkFaceListener::on_datagram(std::size_t size, Clock::time_point arrival,
                                       std::uint64_t arrival_realtime_ns) {
  {
    std::lock_guard lock(mutex_);
    ++datagrams_;
  }
  const wire::LiveLinkFaceStatus status =
      wire::decode_live_link_face(std::span(buffer_.data(), size), packet_);
  if (status != wire::LiveLinkFaceStatus::kOk) {
    return bad_input_.report(reason_of(status),
                             "live link face: a " + std::to_string(size) + "-byte datagram from " +
                                 sender_.address().to_string() + " is " +
                                 std::string(wire::live_link_face_status_name(status)));
  }
  std::uint32_t source_id = 0;
  std::uint32_t revision = 0;
  std::uint64_t sequence = 0;
  {
    std::lock_guard lock(mutex_);
    Slot* slot = slot_of(packet_.device_id, arrival);
    if (!slot) {
      return bad_input_.report(BadInput::kLiveLinkFaceDeviceLimit,
                               "live link face: device " + packet_.device_id + " from " +
                                   sender_.address().to_string() + ": " +
                                   std::to_string(slots_.size()) +
                                   " devices are live (live_link_face_max_devices)");
    }
    LiveLinkFaceDevice& device = slot->device;
    if (device.is_stale) {
      device.is_stale = false;
      spdlog::info("live link face: source {} '{}' (device {}) resumed", device.source_id,
                   device.subject_name, device.device_id);
    }
    slot->last_heard = arrival;
    if (!slot->is_described || device.subject_name != packet_.subject_name) {
      slot->is_described = true;
      ++device.revision;
      device.subject_name = packet_.subject_name;
      spdlog::info("live link face: device {} '{}' is source {} (revision {})", device.device_id,
                   device.subject_name, device.source_id, device.revision);
      describe(*slot, static_cast<double>(packet_.rate_numerator) / packet_.rate_denominator);
    }
    ++device.frames;
    device.lost_frames += packet_.has_curves ? 0 : 1;
    source_id = device.source_id;
    revision = device.revision;
    sequence = device.frames;
  }

  const std::size_t M = markers_->marker_count();
  packed_.assign(3 * M, 0.0f);
  bool is_tracked = packet_.has_curves;
  if (is_tracked) {
    std::copy(packet_.curves.begin(), packet_.curves.end(), curves_.begin());
    is_tracked = markers_->frame(curves_, weights_, positions_cm_);
  }
  if (is_tracked) {
    for (std::size_t m = 0; m < M; ++m) {
      for (int a = 0; a < 3; ++a)
        packed_[3 * m + a] = static_cast<float>(positions_cm_(static_cast<Eigen::Index>(m), a));
    }
  }
  std::fill(validity_.begin(), validity_.end(), is_tracked ? 1 : 0);
  frame_.Clear();
  frame_.set_source_id(source_id);
  frame_.set_description_revision(revision);
  frame_.set_sequence(sequence);
  frame_.set_capture_time_ns(arrival_realtime_ns);
  *frame_.mutable_timecode() = timecode_of(packet_);
  wire::pack_markers(packed_, validity_, frame_);
  latency_.observe(Clock::now() - arrival);
  // The curves go along for the rigs driven by them (RIG_DRIVE_CURVES), with a face only.
  ingest_.frame(frame_,
                is_tracked ? std::span<const float>(packet_.curves) : std::span<const float>());
}

std::vector<LiveLinkFaceDevice> LiveLinkFaceListener::devices() const {
  std::lock_guard lock(mutex_);
  std::vector<LiveLinkFaceDevice> out;
  for (const Slot& slot : slots_) {
    if (slot.is_used) out.push_back(slot.device);
  }
  return out;
}

std::uint64_t LiveLinkFaceListener::datagrams() const {
  std::lock_guard lock(mutex_);
  return datagrams_;
}

void LiveLinkFaceListener::add_metrics(MetricsText& m) const {
  const std::vector<LiveLinkFaceDevice> now = devices();
  m.family("facerelay_live_link_face_datagrams_total", "counter",
           "UDP datagrams received on the Live Link Face port, good or bad.");
  m.sample("facerelay_live_link_face_datagrams_total", "", static_cast<double>(datagrams()));
  m.family("facerelay_live_link_face_frames_total", "counter",
           "Frames of each Live Link Face device handed to ingest (header-only ones included).");
  for (const auto& d : now)
    m.sample("facerelay_live_link_face_frames_total", labels_of(d), static_cast<double>(d.frames));
  m.family("facerelay_live_link_face_device_stale", "gauge",
           "1 while a Live Link Face device has sent nothing for live_link_face_timeout_ms.");
  for (const auto& d : now)
    m.sample("facerelay_live_link_face_device_stale", labels_of(d), d.is_stale ? 1.0 : 0.0);
  m.family("facerelay_live_link_face_stale_total", "counter",
           "Times each Live Link Face device went stale.");
  for (const auto& d : now)
    m.sample("facerelay_live_link_face_stale_total", labels_of(d),
             static_cast<double>(d.stale_count));
}

}  // namespace facerelay::server
