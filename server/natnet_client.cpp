#include "server/natnet_client.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/asio/ip/address.hpp>
#include <boost/asio/ip/multicast.hpp>
#include <boost/asio/post.hpp>

#include "proto/wire/length_unit.h"
#include "proto/wire/marker_packing.h"

namespace facerelay::server {
namespace {

namespace asio = boost::asio;
namespace natnet = wire::natnet;
using asio::ip::udp;
using boost::system::error_code;
using Clock = std::chrono::steady_clock;

constexpr std::size_t kReceiveBufferBytes = 64 * 1024;
constexpr natnet::Version kRequestedVersion{4, 1, 0, 0};

std::uint64_t realtime_ns() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
}

BadInput reason_of(natnet::DecodeStatus status) {
  switch (status) {
    case natnet::DecodeStatus::kShort:
      return BadInput::kNatnetShort;
    case natnet::DecodeStatus::kTruncated:
      return BadInput::kNatnetTruncated;
    case natnet::DecodeStatus::kWrongVersion:
      return BadInput::kNatnetWrongVersion;
    case natnet::DecodeStatus::kWrongCount:
      return BadInput::kNatnetWrongCount;
    case natnet::DecodeStatus::kOk:
    case natnet::DecodeStatus::kUnknownMessage:
      break;
  }
  return BadInput::kNatnetUnknownMessage;
}

// NatNet's timecode, hh << 24 | mm << 16 | ss << 8 | ff (PacketClient's DecodeTimecode).
void set_timecode(std::uint32_t timecode, std::uint32_t subframe, v1::Timecode& out) {
  out.Clear();
  if (timecode == 0 && subframe == 0) return;
  out.set_hours((timecode >> 24) & 0xff);
  out.set_minutes((timecode >> 16) & 0xff);
  out.set_seconds((timecode >> 8) & 0xff);
  out.set_frames(timecode & 0xff);
  out.set_subframe(subframe);
}

// True when every entry names its labeled marker by id: no model definitions needed.
bool is_all_ids(const NatnetMapping& mapping) {
  return std::all_of(mapping.markers.begin(), mapping.markers.end(),
                     [](const NatnetMappingEntry& e) { return e.id.has_value(); });
}

}  // namespace

NatnetClient::NatnetClient(asio::io_context& io, NatnetClientOptions options, Ingest& ingest,
                           BadInputCounters& bad_input)
    : options_(std::move(options)),
      ingest_(ingest),
      bad_input_(bad_input),
      label_(options_.server_address + ":" + std::to_string(options_.command_port)),
      strand_(asio::make_strand(io)),
      server_(asio::ip::make_address(options_.server_address), options_.command_port),
      command_socket_(strand_),
      data_socket_(strand_),
      timer_(strand_),
      command_buffer_(kReceiveBufferBytes),
      data_buffer_(kReceiveBufferBytes) {
  const asio::ip::address local = asio::ip::make_address(options_.local_address);
  command_socket_.open(server_.protocol());
  command_socket_.bind(udp::endpoint(local, 0));
  command_port_ = command_socket_.local_endpoint().port();
  // Room for bursts of frames (the kernel caps it at net.core.rmem_max); bounded either way.
  error_code ignored;
  command_socket_.set_option(asio::socket_base::receive_buffer_size(1 << 20), ignored);
  if (!options_.multicast_group.empty()) {
    const asio::ip::address group = asio::ip::make_address(options_.multicast_group);
    data_socket_.open(udp::v4());
    data_socket_.set_option(udp::socket::reuse_address(true));
    data_socket_.bind(udp::endpoint(asio::ip::address_v4::any(), options_.data_port));
    if (local.is_v4() && !local.is_unspecified()) {
      data_socket_.set_option(asio::ip::multicast::join_group(group.to_v4(), local.to_v4()));
    } else {
      data_socket_.set_option(asio::ip::multicast::join_group(group));
    }
    data_port_ = data_socket_.local_endpoint().port();
    data_socket_.set_option(asio::socket_base::receive_buffer_size(1 << 20), ignored);
  }
  index_of_id_.reserve(options_.mapping.markers.size());
  positions_.resize(3 * options_.mapping.markers.size());
  validity_.resize(options_.mapping.markers.size());
  // Entries by id need no model definitions: the source is described at once when all are.
  if (is_all_ids(options_.mapping)) {
    for (std::size_t i = 0; i < options_.mapping.markers.size(); ++i)
      index_of_id_[*options_.mapping.markers[i].id] = i;
    has_definitions_ = true;
    publish_description();
  }
  spdlog::info(
      "natnet: client of {} ({}), command socket {}:{}{}, source {} '{}' ({} markers in {})",
      label_, options_.multicast_group.empty() ? "unicast" : "multicast", options_.local_address,
      command_port_,
      options_.multicast_group.empty()
          ? std::string()
          : ", data port " + std::to_string(data_port_) + " group " + options_.multicast_group,
      options_.source_id, options_.mapping.source_name, options_.mapping.markers.size(),
      units_name(options_.mapping.units));
}

void NatnetClient::start() {
  asio::post(strand_, [this] {
    if (is_stopped_) return;
    last_command_ = Clock::time_point();
    do_receive_command();
    if (data_socket_.is_open()) do_receive_data();
    do_tick();
  });
}

void NatnetClient::stop() {
  asio::post(strand_, [this] {
    if (is_stopped_) return;
    is_stopped_ = true;
    error_code ignored;
    command_socket_.close(ignored);
    data_socket_.close(ignored);
    timer_.cancel();
    is_up_ = false;
  });
}

void NatnetClient::do_receive_command() {
  command_socket_.async_receive_from(
      asio::buffer(command_buffer_), command_sender_,
      asio::bind_executor(strand_, [this](error_code ec, std::size_t n) {
        if (ec == asio::error::operation_aborted || is_stopped_) return;
        if (ec) {
          // A unicast send to a port with no listener comes back as connection_refused.
          if (ec != asio::error::connection_refused)
            spdlog::warn("natnet: {}: receive: {}", label_, ec.message());
        } else {
          on_datagram(std::string_view(command_buffer_.data(), n), command_sender_, true);
        }
        do_receive_command();
      }));
}

void NatnetClient::do_receive_data() {
  data_socket_.async_receive_from(
      asio::buffer(data_buffer_), data_sender_,
      asio::bind_executor(strand_, [this](error_code ec, std::size_t n) {
        if (ec == asio::error::operation_aborted || is_stopped_) return;
        if (ec) {
          spdlog::warn("natnet: {}: data receive: {}", label_, ec.message());
        } else {
          on_datagram(std::string_view(data_buffer_.data(), n), data_sender_, false);
        }
        do_receive_data();
      }));
}

void NatnetClient::do_tick() {
  const Clock::time_point now = Clock::now();
  if (is_up_ && now - last_frame_ > options_.stale_timeout) {
    is_up_ = false;
    ++stale_count_;
    spdlog::warn("natnet: {}: no frame for {} ms: stale; connecting again", label_,
                 options_.stale_timeout.count());
  }
  if (now - last_command_ >= options_.command_interval) {
    last_command_ = now;
    // While stale the handshake restarts (a restarted server may speak another version);
    // the version known so far still decodes the frames of a server that just resumes.
    if (!version_ || (!is_up_ && stale_count_ > 0)) {
      send_command(natnet::encode_connect(kRequestedVersion));
    } else if (!has_definitions_) {
      send_command(natnet::encode_request_model_definitions());
    } else if (options_.multicast_group.empty()) {
      send_command(natnet::encode_keep_alive());
    }
  }
  const auto period = std::clamp<std::chrono::milliseconds>(
      std::min(options_.stale_timeout, options_.command_interval) / 4, std::chrono::milliseconds(5),
      std::chrono::milliseconds(250));
  timer_.expires_after(period);
  timer_.async_wait(asio::bind_executor(strand_, [this](error_code ec) {
    if (ec == asio::error::operation_aborted || is_stopped_) return;
    do_tick();
  }));
}

void NatnetClient::send_command(const std::string& packet) {
  auto bytes = std::make_shared<const std::string>(packet);
  command_socket_.async_send_to(asio::buffer(*bytes), server_,
                                asio::bind_executor(strand_, [bytes](error_code, std::size_t) {}));
}

void NatnetClient::report(natnet::DecodeStatus status, const std::string& what) {
  bad_input_.report(reason_of(status), "natnet: " + label_ + ": " + what + " (" +
                                           std::string(natnet::decode_status_name(status)) + ")");
}

void NatnetClient::on_datagram(std::string_view bytes, const udp::endpoint& sender,
                               bool is_command_socket) {
  const std::uint64_t arrival_ns = realtime_ns();
  if (is_command_socket && sender != server_) {
    return bad_input_.report(BadInput::kNatnetForeignSender,
                             "natnet: " + label_ + ": a datagram from " +
                                 sender.address().to_string() + ":" +
                                 std::to_string(sender.port()) + ", not the server");
  }
  natnet::Packet packet;
  const natnet::DecodeStatus status = natnet::decode_packet(bytes, packet);
  if (status != natnet::DecodeStatus::kOk) {
    return report(status, "a " + std::to_string(bytes.size()) + "-byte datagram");
  }
  switch (packet.id) {
    case natnet::MessageId::kServerInfo:
      return on_server_info(packet.payload);
    case natnet::MessageId::kModelDef:
      return on_model_definitions(packet.payload);
    case natnet::MessageId::kFrameOfData:
      return on_frame(packet.payload, arrival_ns);
    case natnet::MessageId::kResponse:
    case natnet::MessageId::kMessageString:
    case natnet::MessageId::kUnrecognizedRequest:
    case natnet::MessageId::kKeepAlive:
      return;  // answers to nothing this client asks, or to keep-alives
    default:
      return bad_input_.report(
          BadInput::kNatnetUnknownMessage,
          "natnet: " + label_ + ": message id " + std::to_string(static_cast<unsigned>(packet.id)));
  }
}

void NatnetClient::on_server_info(std::string_view payload) {
  natnet::ServerInfo info;
  const natnet::DecodeStatus status = natnet::decode_server_info(payload, info);
  if (status != natnet::DecodeStatus::kOk) return report(status, "a server description");
  if (!info.natnet_version.is_supported()) {
    return bad_input_.report(BadInput::kNatnetWrongVersion,
                             "natnet: " + label_ + ": '" + info.application_name +
                                 "' speaks NatNet " + natnet::version_name(info.natnet_version) +
                                 "; this client reads 3.x and 4.x");
  }
  const bool is_new = !version_ || !(*version_ == info.natnet_version);
  version_ = info.natnet_version;
  if (is_new) {
    const auto& a = info.application_version;
    spdlog::info("natnet: {}: '{}' {}.{}.{}.{} speaks NatNet {}, {} data on port {}", label_,
                 info.application_name, a[0], a[1], a[2], a[3],
                 natnet::version_name(info.natnet_version),
                 info.is_multicast ? "multicast" : "unicast", info.data_port);
    if (info.is_multicast == options_.multicast_group.empty()) {
      spdlog::warn(
          "natnet: {}: the server streams {}, this client listens {} (set "
          "--natnet-multicast-group to match Motive's Transmission Type)",
          label_, info.is_multicast ? "multicast" : "unicast",
          options_.multicast_group.empty() ? "unicast" : "multicast");
    }
  }
  // Ask for the definitions now (and again on every resume: names may have changed; the
  // ones known serve until the answer, unless the version changed).
  const bool is_by_id = is_all_ids(options_.mapping);
  if (!is_by_id && is_new) has_definitions_ = false;
  last_command_ = Clock::now();
  send_command(is_by_id ? natnet::encode_keep_alive() : natnet::encode_request_model_definitions());
}

void NatnetClient::on_model_definitions(std::string_view payload) {
  if (!version_) {
    return bad_input_.report(BadInput::kNatnetUndescribed,
                             "natnet: " + label_ +
                                 ": model definitions before the server's "
                                 "description (its NatNet version)");
  }
  natnet::ModelDefinitions definitions;
  const natnet::DecodeStatus status =
      natnet::decode_model_definitions(payload, *version_, definitions);
  if (status != natnet::DecodeStatus::kOk) return report(status, "model definitions");
  std::vector<std::string> unresolved;
  const std::vector<std::optional<std::int32_t>> ids =
      resolve_natnet_ids(options_.mapping, definitions, unresolved);
  std::unordered_map<std::int32_t, std::size_t> index_of_id;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (ids[i]) index_of_id[*ids[i]] = i;
  }
  for (const std::string& line : unresolved) {
    spdlog::warn("natnet: {}: mapping: {}; that marker stays invalid", label_, line);
  }
  if (!definitions.is_complete) {
    spdlog::warn(
        "natnet: {}: the model definitions hold a dataset this client cannot skip in "
        "NatNet {}; the marker sets before it are used",
        label_, natnet::version_name(*version_));
  }
  const bool is_changed = !has_definitions_ || index_of_id != index_of_id_;
  index_of_id_ = std::move(index_of_id);
  has_definitions_ = true;
  if (is_changed) {
    std::string sets;
    for (const auto& set : definitions.marker_sets)
      sets += (sets.empty() ? "" : ", ") + set.name + " (" +
              std::to_string(set.marker_names.size()) + ")";
    spdlog::info("natnet: {}: marker sets {}; {} of the mapping's {} markers resolved", label_,
                 sets.empty() ? std::string("none") : sets, index_of_id_.size(),
                 options_.mapping.markers.size());
    publish_description();
    has_logged_unmapped_ = false;
  }
}

void NatnetClient::publish_description() {
  v1::StreamDescription description;
  description.set_source_id(options_.source_id);
  description.set_revision(++revision_);
  description.set_source_name(options_.mapping.source_name);
  for (const NatnetMappingEntry& e : options_.mapping.markers)
    description.add_marker_names(e.layout_name);
  description.set_unit(wire::length_unit(options_.mapping.units));
  description.set_frame_rate_hz(options_.mapping.frame_rate_hz);
  ingest_.description(description);
}

void NatnetClient::on_frame(std::string_view payload, std::uint64_t arrival_ns) {
  if (!version_ || !has_definitions_) {
    if (!version_ && !is_up_) last_command_ = Clock::time_point();  // connect at the next tick
    return bad_input_.report(BadInput::kNatnetUndescribed,
                             "natnet: " + label_ + ": a frame before the server's " +
                                 (version_ ? "model definitions" : "description"));
  }
  const natnet::DecodeStatus status = natnet::decode_frame_of_data(payload, *version_, frame_);
  if (status != natnet::DecodeStatus::kOk) {
    return report(status, "a " + std::to_string(payload.size()) + "-byte frame of data");
  }
  const double to_unit = unit_scale(Units::Metres, options_.mapping.units);
  std::fill(validity_.begin(), validity_.end(), std::uint8_t{0});
  std::fill(positions_.begin(), positions_.end(), 0.0f);
  std::size_t non_finite = 0;
  std::string unmapped;  // the first frame's labeled ids the mapping does not use, logged once
  for (const natnet::LabeledMarker& m : frame_.labeled_markers) {
    const auto found = index_of_id_.find(m.id);
    if (found == index_of_id_.end() && !has_logged_unmapped_ && unmapped.size() < 400) {
      unmapped += (unmapped.empty() ? "" : " ") + std::to_string(m.id) + " (" +
                  std::to_string(m.model_id()) + ":" + std::to_string(m.marker_id()) + ")";
    }
    if (found == index_of_id_.end() || m.is_occluded()) continue;
    if (!(std::isfinite(m.x_m) && std::isfinite(m.y_m) && std::isfinite(m.z_m))) {
      ++non_finite;  // pack_markers would send it as invalid unseen: counted here
      continue;
    }
    float* p = &positions_[3 * found->second];
    p[0] = static_cast<float>(m.x_m * to_unit);
    p[1] = static_cast<float>(m.y_m * to_unit);
    p[2] = static_cast<float>(m.z_m * to_unit);
    validity_[found->second] = 1;
  }
  marker_frame_.set_source_id(options_.source_id);
  marker_frame_.set_description_revision(revision_);
  marker_frame_.set_sequence(static_cast<std::uint32_t>(frame_.frame_number));
  marker_frame_.set_capture_time_ns(arrival_ns);
  marker_frame_.set_source_time_s(frame_.timestamp_s);
  set_timecode(frame_.timecode, frame_.timecode_subframe, *marker_frame_.mutable_timecode());
  if (marker_frame_.timecode().ByteSizeLong() == 0) marker_frame_.clear_timecode();
  wire::pack_markers(positions_, validity_, marker_frame_);
  if (non_finite > 0) {
    bad_input_.report(BadInput::kNanPositions,
                      "natnet: " + label_ + ": frame " + std::to_string(frame_.frame_number) +
                          " has " + std::to_string(non_finite) +
                          " labeled marker(s) with NaN or infinite coordinates");
  }

  if (!has_logged_unmapped_) {
    has_logged_unmapped_ = true;
    if (!unmapped.empty()) {
      spdlog::info("natnet: {}: labeled markers the mapping does not use (id (model:member)): {}",
                   label_, unmapped);
    }
  }
  last_frame_ = Clock::now();
  if (!is_up_) {
    is_up_ = true;
    if (stale_count_ > 0) {
      spdlog::info("natnet: {}: frames again (frame {}): up", label_, frame_.frame_number);
    } else {
      spdlog::info("natnet: {}: first frame (frame {})", label_, frame_.frame_number);
    }
  }
  ++frames_in_;
  ingest_.frame(marker_frame_);
}

void NatnetClient::add_metrics(MetricsText& metrics) const {
  const std::string labels = MetricsText::label("server", label_);
  metrics.family("facerelay_natnet_server_up", "gauge",
                 "1 while the NatNet server's frames arrive within the stale timeout.");
  metrics.sample("facerelay_natnet_server_up", labels, is_up_ ? 1.0 : 0.0);
  metrics.family("facerelay_natnet_frames_total", "counter",
                 "NatNet frames of data decoded and handed to ingest.");
  metrics.sample("facerelay_natnet_frames_total", labels, static_cast<double>(frames_in_.load()));
  metrics.family("facerelay_natnet_stale_total", "counter",
                 "Times the NatNet server sent no frame within the stale timeout.");
  metrics.sample("facerelay_natnet_stale_total", labels, static_cast<double>(stale_count_.load()));
}

}  // namespace facerelay::server
