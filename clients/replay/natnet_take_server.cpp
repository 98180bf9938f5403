#include "clients/replay/natnet_take_server.h"

#include <arpa/inet.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <limits>
#include <stdexcept>

namespace facerelay::replay {
namespace {

namespace natnet = wire::natnet;

std::runtime_error socket_error(const std::string& what) {
  return std::runtime_error("natnet server: " + what + ": " + std::strerror(errno));
}

}  // namespace

NatnetTakeServer::NatnetTakeServer(const Take& take, NatnetTakeServerOptions options)
    : take_(take), options_(std::move(options)) {
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(options_.port);
  if (::inet_pton(AF_INET, options_.host.c_str(), &address.sin_addr) != 1) {
    throw std::runtime_error("natnet server: '" + options_.host + "' is no IPv4 address");
  }
  socket_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (socket_ < 0) throw socket_error("socket");
  if (::bind(socket_, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0) {
    const std::runtime_error e =
        socket_error("bind " + options_.host + ":" + std::to_string(options_.port));
    ::close(socket_);
    throw e;
  }
  socklen_t length = sizeof address;
  ::getsockname(socket_, reinterpret_cast<sockaddr*>(&address), &length);
  port_ = ntohs(address.sin_port);
  const int send_buffer = 4 << 20;
  ::setsockopt(socket_, SOL_SOCKET, SO_SNDBUF, &send_buffer, sizeof send_buffer);
}

NatnetTakeServer::~NatnetTakeServer() {
  if (socket_ >= 0) ::close(socket_);
}

void NatnetTakeServer::send(const std::string& bytes) {
  if (!has_client_) return;
  ::sendto(socket_, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&client_),
           sizeof client_);
}

void NatnetTakeServer::poll(int timeout_ms) {
  char buffer[2048];
  for (int wait = timeout_ms;; wait = 0) {
    pollfd p{socket_, POLLIN, 0};
    if (::poll(&p, 1, wait) <= 0) return;
    sockaddr_in sender{};
    socklen_t length = sizeof sender;
    const ssize_t n = ::recvfrom(socket_, buffer, sizeof buffer, 0,
                                 reinterpret_cast<sockaddr*>(&sender), &length);
    if (n < 0) return;
    natnet::Packet packet;
    if (natnet::decode_packet(std::string_view(buffer, static_cast<std::size_t>(n)), packet) !=
        natnet::DecodeStatus::kOk) {
      continue;
    }
    switch (packet.id) {
      case natnet::MessageId::kConnect: {
        client_ = sender;  // the newest client gets the frames
        has_client_ = true;
        ++counters_.connects;
        natnet::ServerInfo info;
        info.application_name = "facerelay-replay";
        info.application_version = {1, 0, 0, 0};
        info.natnet_version = options_.version;
        info.high_resolution_clock_frequency = 1'000'000'000;
        info.data_port = natnet::kDefaultDataPort;
        info.is_multicast = false;
        send(natnet::encode_server_info(info));
        break;
      }
      case natnet::MessageId::kRequestModelDef: {
        if (!has_client_) break;
        ++counters_.model_requests;
        natnet::ModelDefinitions definitions;
        definitions.marker_sets.push_back({options_.marker_set_name, take_.marker_names});
        send(natnet::encode_model_definitions(definitions, options_.version));
        break;
      }
      case natnet::MessageId::kKeepAlive:
        ++counters_.keep_alives;
        break;
      default:
        break;
    }
  }
}

void NatnetTakeServer::send_frame(std::size_t f, std::int32_t frame_number, double timestamp_s) {
  const double to_m = unit_scale(take_.units, Units::Metres);
  const std::size_t M = take_.marker_count();
  frame_.frame_number = frame_number;
  frame_.marker_sets.resize(1);
  frame_.marker_sets[0].first = options_.marker_set_name;
  std::vector<float>& set = frame_.marker_sets[0].second;
  set.assign(3 * M, 0.0f);
  frame_.labeled_markers.clear();
  for (std::size_t m = 0; m < M; ++m) {
    if (!take_.is_valid(f, m)) continue;
    const Eigen::Vector3d& p = take_.position(f, m);
    natnet::LabeledMarker marker;
    marker.id = natnet::labeled_marker_id(1, static_cast<std::uint16_t>(m + 1));
    marker.x_m = static_cast<float>(p.x() * to_m);
    marker.y_m = static_cast<float>(p.y() * to_m);
    marker.z_m = static_cast<float>(p.z() * to_m);
    marker.size_m = 0.003f;
    marker.params = 0x04;  // model solved
    for (int a = 0; a < 3; ++a) set[3 * m + static_cast<std::size_t>(a)] = (&marker.x_m)[a];
    frame_.labeled_markers.push_back(marker);
  }
  frame_.timestamp_s = timestamp_s;
  const auto ns = static_cast<std::uint64_t>(timestamp_s * 1e9);
  frame_.camera_mid_exposure_ticks = ns;
  frame_.camera_data_received_ticks = ns;
  frame_.transmit_ticks = ns;
  if (f < take_.timecodes.size() && take_.timecodes[f]) {
    const Timecode& t = *take_.timecodes[f];
    frame_.timecode = static_cast<std::uint32_t>((t.hours & 0xff) << 24 | (t.minutes & 0xff) << 16 |
                                                 (t.seconds & 0xff) << 8 | (t.frames & 0xff));
  } else {
    frame_.timecode = 0;
  }
  last_frame_ = natnet::encode_frame_of_data(frame_, options_.version);
  send(last_frame_);
  ++counters_.frames;
}

void NatnetTakeServer::send_garbage(std::mt19937& random) {
  std::string bytes;
  const auto pick = [&random](std::size_t n) { return static_cast<std::size_t>(random() % n); };
  switch (pick(7)) {
    case 0:  // short: less than a header
      bytes.assign(pick(4), '\x07');
      break;
    case 1:  // truncated: a prefix of the last frame, its header's byte count unchanged
      bytes = last_frame_.substr(0, 4 + pick(last_frame_.size() - 4));
      break;
    case 2: {  // a wrong count: the marker set count (payload offset 4) made absurd
      bytes = last_frame_;
      const std::int32_t count = pick(2) ? -1 - static_cast<std::int32_t>(pick(1000))
                                         : 100000 + static_cast<std::int32_t>(pick(1000000));
      std::memcpy(bytes.data() + 8, &count, sizeof count);
      break;
    }
    case 3: {  // an unknown message id
      bytes = last_frame_;
      const auto id = static_cast<std::uint16_t>(200 + pick(60000));
      std::memcpy(bytes.data(), &id, sizeof id);
      break;
    }
    case 4: {  // a server description of an unsupported NatNet version
      natnet::ServerInfo info;
      info.application_name = "impostor";
      info.natnet_version = {static_cast<std::uint8_t>(pick(2) ? 2 : 5 + pick(200)), 0, 0, 0};
      bytes = natnet::encode_server_info(info);
      break;
    }
    case 5:  // random bytes
      bytes.resize(pick(600));
      for (char& c : bytes) c = static_cast<char>(random());
      break;
    default: {  // the last frame again with NaN coordinates: same frame number
      natnet::FrameOfData copy = frame_;
      for (natnet::LabeledMarker& m : copy.labeled_markers) {
        if (pick(2)) m.y_m = std::numeric_limits<float>::quiet_NaN();
      }
      bytes = natnet::encode_frame_of_data(copy, options_.version);
      break;
    }
  }
  send(bytes);
  ++counters_.garbage;
}

}  // namespace facerelay::replay
