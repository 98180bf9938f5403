#include "clients/lib/live_link_face_sender.h"

#include <cmath>

#include <boost/asio/buffer.hpp>

#include "clients/lib/errors.h"
#include "core/errors.h"

namespace facerelay::client {

using boost::asio::ip::udp;

wire::LiveLinkFacePacket live_link_face_packet(const Take& take, std::size_t f,
                                               const std::string& device_id,
                                               const std::string& subject_name) {
  if (f >= take.frame_count()) {
    throw InvalidInputError("live_link_face_packet: frame " + std::to_string(f) + " of " +
                            std::to_string(take.frame_count()));
  }
  for (const std::string* s : {&device_id, &subject_name}) {
    if (s->size() > wire::kLiveLinkFaceMaxStringBytes) {
      throw InvalidInputError("live_link_face_packet: '" + *s + "' is longer than " +
                              std::to_string(wire::kLiveLinkFaceMaxStringBytes) + " bytes");
    }
  }
  wire::LiveLinkFacePacket p;
  p.device_id = device_id;
  p.subject_name = subject_name;
  if (f < take.timecodes.size() && take.timecodes[f]) {
    const Timecode& tc = *take.timecodes[f];
    p.frame_number = ((tc.hours * 60 + tc.minutes) * 60 + tc.seconds) * tc.base_rate + tc.frames;
    p.subframe = static_cast<float>(tc.subframe);
    p.rate_numerator = tc.base_rate;
  } else {
    const double frames = take.timestamps_s[f] * 60.0;
    p.frame_number = static_cast<std::int32_t>(std::floor(frames));
    p.subframe = static_cast<float>(frames - std::floor(frames));
    p.rate_numerator = 60;
  }
  p.rate_denominator = 1;
  p.has_curves = take.frame_valid[f] != 0;
  const auto& names = wire::live_link_face_curve_names();
  for (std::size_t i = 0; i < names.size(); ++i) {
    const int c = take.channel_index(std::string(names[i]));
    if (c < 0) {
      throw InvalidInputError("live_link_face_packet: the take has no curve '" +
                              std::string(names[i]) + "' (is it a Live Link Face CSV take?)");
    }
    p.curves[i] =
        p.has_curves ? static_cast<float>(take.channel(f, static_cast<std::size_t>(c))) : 0.0f;
  }
  return p;
}

LiveLinkFaceSender::LiveLinkFaceSender(const std::string& host, std::uint16_t port) : socket_(io_) {
  boost::system::error_code ec;
  udp::resolver resolver(io_);
  const udp::resolver::results_type endpoints = resolver.resolve(host, std::to_string(port), ec);
  if (ec || endpoints.empty()) {
    throw ConnectionError("LiveLinkFaceSender: cannot resolve '" + host + "': " + ec.message());
  }
  target_ = *endpoints.begin();
  socket_.open(target_.protocol(), ec);
  if (ec) throw ConnectionError("LiveLinkFaceSender: cannot open a UDP socket: " + ec.message());
}

void LiveLinkFaceSender::send(const wire::LiveLinkFacePacket& packet) {
  buffer_.clear();
  wire::encode_live_link_face(packet, buffer_);
  send_bytes(buffer_);
}

void LiveLinkFaceSender::send_bytes(const std::string& bytes) {
  boost::system::error_code ec;
  socket_.send_to(boost::asio::buffer(bytes), target_, 0, ec);
  if (ec) throw ConnectionError("LiveLinkFaceSender: send: " + ec.message());
  ++datagrams_;
  bytes_ += bytes.size();
}

}  // namespace facerelay::client
