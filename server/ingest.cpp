#include "server/ingest.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <utility>
#include <vector>

#include <spdlog/spdlog.h>

#include "proto/wire/length_unit.h"
#include "proto/wire/marker_packing.h"

namespace facerelay::server {

namespace {

std::chrono::nanoseconds steady_now() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::steady_clock::now().time_since_epoch());
}

CheckedFrame refused(BadInput reason, std::string error) {
  return {nullptr, reason, std::move(error)};
}

// Marks every valid marker with a NaN or infinite coordinate invalid; returns how many.
std::size_t drop_non_finite(MarkerSample& sample) {
  std::size_t dropped = 0;
  for (std::size_t i = 0; i < sample.validity.size(); ++i) {
    const float* p = &sample.positions[3 * i];
    if (sample.validity[i] != 0 &&
        !(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) {
      sample.validity[i] = 0;
      ++dropped;
    }
  }
  return dropped;
}

}  // namespace

Ingest::Ingest(BadInputCounters& bad_input, FrameSink sink, IngestOptions options)
    : bad_input_(bad_input), sink_(std::move(sink)), options_(options) {}

std::size_t Ingest::drop_implausible(MarkerSample& sample) const {
  const Units units = *sample.description->units;
  const double limit =
      options_.max_marker_coordinate_m * unit_scale(Units::Metres, units);  // in the frame's unit
  std::size_t dropped = 0;
  const std::size_t count = sample.validity.size();
  for (std::size_t i = 0; i < count; ++i) {
    if (sample.validity[i] == 0) continue;
    const float* p = &sample.positions[3 * i];
    if (std::abs(p[0]) > limit || std::abs(p[1]) > limit || std::abs(p[2]) > limit) {
      sample.validity[i] = 0;
      ++dropped;
    }
  }
  const std::shared_ptr<const MarkerSample> neutral =
      options_.neutrals ? options_.neutrals->find(sample.description->source_id) : nullptr;
  if (!neutral || !neutral->description->units) return dropped;

  // The neutral's radius, in the frame's unit.
  std::array<double, 3> centroid = {0.0, 0.0, 0.0};
  std::size_t neutral_valid = 0;
  for (std::size_t i = 0; i < neutral->validity.size(); ++i) {
    if (neutral->validity[i] == 0) continue;
    for (std::size_t a = 0; a < 3; ++a) centroid[a] += neutral->positions[3 * i + a];
    ++neutral_valid;
  }
  if (neutral_valid == 0) return dropped;
  for (double& c : centroid) c /= static_cast<double>(neutral_valid);
  double radius = 0.0;
  for (std::size_t i = 0; i < neutral->validity.size(); ++i) {
    if (neutral->validity[i] == 0) continue;
    double d2 = 0.0;
    for (std::size_t a = 0; a < 3; ++a) {
      const double d = neutral->positions[3 * i + a] - centroid[a];
      d2 += d * d;
    }
    radius = std::max(radius, std::sqrt(d2));
  }
  radius = std::max(radius * unit_scale(*neutral->description->units, units),
                    unit_scale(Units::Centimetres, units));
  const double bound = options_.marker_range_factor * radius;

  // The frame's median marker, per axis.
  std::array<double, 3> median = {0.0, 0.0, 0.0};
  std::vector<float> axis;
  axis.reserve(count);
  for (std::size_t a = 0; a < 3; ++a) {
    axis.clear();
    for (std::size_t i = 0; i < count; ++i) {
      if (sample.validity[i] != 0) axis.push_back(sample.positions[3 * i + a]);
    }
    if (axis.empty()) return dropped;
    const auto middle = axis.begin() + static_cast<std::ptrdiff_t>(axis.size() / 2);
    std::nth_element(axis.begin(), middle, axis.end());
    median[a] = *middle;
  }
  for (std::size_t i = 0; i < count; ++i) {
    if (sample.validity[i] == 0) continue;
    double d2 = 0.0;
    for (std::size_t a = 0; a < 3; ++a) {
      const double d = sample.positions[3 * i + a] - median[a];
      d2 += d * d;
    }
    if (d2 > bound * bound) {
      sample.validity[i] = 0;
      ++dropped;
    }
  }
  return dropped;
}

void Ingest::datagram(std::string_view bytes) {
  v1::Datagram datagram;
  if (!datagram.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    return bad_input_.report(
        BadInput::kMalformedDatagram,
        "a " + std::to_string(bytes.size()) + "-byte UDP datagram is not a Datagram");
  }
  if (datagram.content_case() == v1::Datagram::kFragment) {
    std::string message;
    wire::FragmentStatus status;
    {
      std::lock_guard lock(mutex_);
      status = reassembler_.add(datagram.fragment(), steady_now(), reassembled_);
      if (status == wire::FragmentStatus::kCompleted) message.swap(reassembled_);
    }
    if (status == wire::FragmentStatus::kMalformed) {
      return bad_input_.report(
          BadInput::kMalformedDatagram,
          "malformed fragment of source " + std::to_string(datagram.fragment().source_id()));
    }
    if (status != wire::FragmentStatus::kCompleted) return;
    if (!datagram.ParseFromString(message) || datagram.content_case() == v1::Datagram::kFragment) {
      return bad_input_.report(
          BadInput::kMalformedDatagram,
          "a reassembled " + std::to_string(message.size()) + "-byte message is not a Datagram");
    }
  }
  switch (datagram.content_case()) {
    case v1::Datagram::kStreamDescription:
      return description(datagram.stream_description());
    case v1::Datagram::kMarkerFrame:
      return frame(datagram.marker_frame());
    default:
      return bad_input_.report(BadInput::kMalformedDatagram, "an empty Datagram");
  }
}

void Ingest::description(const v1::StreamDescription& description) {
  auto published = std::make_shared<Description>();
  published->source_id = description.source_id();
  published->revision = description.revision();
  published->source_name = description.source_name();
  published->marker_names.assign(description.marker_names().begin(),
                                 description.marker_names().end());
  published->units = wire::units_of(description.unit());
  published->frame_rate_hz = description.frame_rate_hz();
  std::lock_guard lock(mutex_);
  const auto [found, is_new] = sources_.try_emplace(description.source_id());
  Source& source = found->second;
  if (is_new) {
    wire::SequenceTrackerOptions tracker;
    tracker.max_jump = options_.max_sequence_jump;
    source.tracker = wire::SequenceTracker(tracker);
  }
  if (source.description && source.description->revision == published->revision &&
      source.description->marker_names == published->marker_names &&
      source.description->units == published->units) {
    return;  // the periodic repeat
  }
  if (published->units) {
    spdlog::info("source {} '{}': revision {}, {} markers in {}", description.source_id(),
                 description.source_name(), description.revision(), description.marker_names_size(),
                 units_name(*published->units));
  } else {
    bad_input_.report(BadInput::kUnspecifiedUnit,
                      "source " + std::to_string(description.source_id()) + " '" +
                          description.source_name() + "': revision " +
                          std::to_string(description.revision()) + " states no unit (unit " +
                          std::to_string(description.unit()) +
                          "); its frames are refused until a description says "
                          "millimetres, centimetres or metres");
  }
  source.description = std::move(published);
  source.filter.reset();  // another marker set or unit: start again
}

CheckedFrame Ingest::checked(const v1::MarkerFrame& frame) const {
  const std::string source_name = "source " + std::to_string(frame.source_id());
  const auto found = sources_.find(frame.source_id());
  if (found == sources_.end() || !found->second.description) {
    return refused(BadInput::kUndescribedSource,
                   source_name +
                       ": no StreamDescription of it has been received yet (send it "
                       "before its frames)");
  }
  const Source& source = found->second;
  const Description& description = *source.description;
  if (frame.description_revision() != description.revision) {
    return refused(BadInput::kUnknownRevision,
                   source_name + ": the frame names description revision " +
                       std::to_string(frame.description_revision()) +
                       ", but the newest description received is revision " +
                       std::to_string(description.revision));
  }
  if (!description.units) {
    return refused(BadInput::kUnspecifiedUnit, source_name + ": its description (revision " +
                                                   std::to_string(description.revision) +
                                                   ") states no length unit");
  }
  const std::size_t marker_count = description.marker_names.size();
  if (frame.marker_count() != marker_count) {
    return refused(BadInput::kWrongMarkerCount,
                   source_name + ": the frame has " + std::to_string(frame.marker_count()) +
                       " markers, the description " + std::to_string(marker_count));
  }
  auto sample = std::make_shared<MarkerSample>();
  sample->positions.resize(3 * marker_count);
  sample->validity.resize(marker_count);
  if (wire::unpack_markers(frame, sample->positions, sample->validity) != wire::UnpackStatus::kOk) {
    return refused(BadInput::kMalformedMarkers,
                   source_name + ": frame " + std::to_string(frame.sequence()) + " has " +
                       std::to_string(frame.positions().size()) + " position bytes and " +
                       std::to_string(frame.validity().size()) + " validity bytes for " +
                       std::to_string(marker_count) + " markers");
  }
  sample->description = source.description;
  sample->sequence = frame.sequence();
  sample->capture_time_ns = frame.capture_time_ns();
  sample->timecode = frame.timecode();
  sample->source_time_s = frame.source_time_s();
  sample->ingest_time = std::chrono::steady_clock::now();
  return {std::move(sample), BadInput::kCount, {}};
}

CheckedFrame Ingest::check(const v1::MarkerFrame& frame) const {
  std::lock_guard lock(mutex_);
  CheckedFrame result = checked(frame);
  if (!result.sample) return result;
  MarkerSample& sample = *result.sample;
  drop_non_finite(sample);
  drop_implausible(sample);
  return result;
}

void Ingest::frame(const v1::MarkerFrame& frame, std::span<const float> curves, bool is_remote) {
  std::lock_guard lock(mutex_);
  CheckedFrame result = checked(frame);
  if (!result.sample) return bad_input_.report(result.reason, result.error);
  MarkerSample& sample = *result.sample;
  sample.curves.assign(curves.begin(), curves.end());
  sample.is_remote = is_remote;
  Source& source = sources_[frame.source_id()];
  const std::size_t non_finite = drop_non_finite(sample);
  const std::size_t implausible = drop_implausible(sample);
  for (const std::uint8_t valid : sample.validity) source.markers_invalid += valid == 0;
  if (implausible > 0) {
    bad_input_.report(BadInput::kImplausibleMarkers,
                      "source " + std::to_string(frame.source_id()) + ": frame " +
                          std::to_string(frame.sequence()) + " has " + std::to_string(implausible) +
                          " valid marker(s) outside the plausible range");
  }
  if (non_finite > 0) {
    bad_input_.report(BadInput::kNanPositions,
                      "source " + std::to_string(frame.source_id()) + ": frame " +
                          std::to_string(frame.sequence()) + " has " + std::to_string(non_finite) +
                          " valid marker(s) with NaN or infinite coordinates");
  }
  ++source.frames_received;
  const wire::SequenceEvent event = source.tracker.observe(frame.sequence());
  if (event.kind == wire::SequenceClass::kJump) {
    return bad_input_.report(BadInput::kSequenceJump,
                             "source " + std::to_string(frame.source_id()) + ": frame " +
                                 std::to_string(frame.sequence()) + " jumps more than " +
                                 std::to_string(options_.max_sequence_jump) + " from " +
                                 std::to_string(source.tracker.highest()) + "; dropped");
  }
  if (!event.is_newest()) {
    return bad_input_.report(BadInput::kStaleFrame, "source " + std::to_string(frame.source_id()) +
                                                        ": frame " +
                                                        std::to_string(frame.sequence()) +
                                                        " is older than one already applied");
  }
  if (options_.marker_filter && !is_remote) {  // a remote frame was filtered where it came in
    if (!source.filter) {
      source.filter.emplace(sample.validity.size(), *sample.description->units,
                            *options_.marker_filter);
    }
    // The capture system's clock when the source has one, else the capture host's.
    const double time_s = sample.source_time_s > 0.0
                              ? sample.source_time_s
                              : static_cast<double>(sample.capture_time_ns) * 1e-9;
    source.filter->filter(time_s, sample.positions, sample.validity);
  }
  source.newest = result.sample;
  sink_(result.sample);
}

void Ingest::reset_filter(std::uint32_t source_id) {
  std::lock_guard lock(mutex_);
  const auto found = sources_.find(source_id);
  if (found != sources_.end() && found->second.filter) found->second.filter->reset();
}

std::shared_ptr<const MarkerSample> Ingest::newest(std::uint32_t source_id,
                                                   std::string& why) const {
  std::lock_guard lock(mutex_);
  const auto found = sources_.find(source_id);
  if (found == sources_.end() || !found->second.description) {
    why = "no StreamDescription of it has been received yet";
    return nullptr;
  }
  if (!found->second.newest) {
    why = "no frame of it has been received yet";
    return nullptr;
  }
  return found->second.newest;
}

void Ingest::add_stats(v1::GetStatsResult& result) const {
  std::lock_guard lock(mutex_);
  for (const auto& [id, source] : sources_) {
    v1::SourceStats& stats = *result.add_sources();
    const wire::SequenceCounters& counters = source.tracker.counters();
    stats.set_source_id(id);
    stats.set_frames_received(source.frames_received);
    stats.set_frames_in_order(counters.in_order);
    stats.set_gaps(counters.gaps);
    stats.set_frames_missing(counters.missing);
    stats.set_frames_duplicate(counters.duplicates);
    stats.set_frames_late(counters.late);
    stats.set_restarts(counters.restarts);
    stats.set_markers_invalid(source.markers_invalid);
  }
  // Datagrams that name no source (unparseable ones, fragments) are reported under
  // source id 0, which no capture source uses.
  v1::SourceStats& unattributed = *result.add_sources();
  unattributed.set_source_id(0);
  unattributed.set_datagrams_malformed(bad_input_.count(BadInput::kMalformedDatagram));
  const wire::ReassemblerCounters& fragments = reassembler_.counters();
  unattributed.set_fragmented_completed(fragments.completed);
  unattributed.set_fragments_duplicate(fragments.duplicate_fragments);
  unattributed.set_fragmented_expired(fragments.expired_incomplete + fragments.evicted_incomplete);
  unattributed.set_fragments_malformed(fragments.malformed);
}

void Ingest::add_metrics(MetricsText& metrics) const {
  metrics.family("facerelay_marker_frames_received_total", "counter",
                 "Marker frames received per source that matched its description.");
  std::lock_guard lock(mutex_);
  for (const auto& [id, source] : sources_) {
    metrics.sample("facerelay_marker_frames_received_total",
                   MetricsText::label("source_id", std::to_string(id)),
                   static_cast<double>(source.frames_received));
  }
}

}  // namespace facerelay::server
