// Fuzz target: NatNet packets (proto/wire/natnet_packet.h), as the daemon's NatNet client
// reads them. The input's first byte picks the NatNet version the decoder assumes (3.0,
// 3.1, 4.0 or 4.1, the byte modulo 4); the rest is one datagram: split into header and
// payload, then decoded as what its message id says (server description, model
// definitions, frame of data). A decoded frame is encoded again and must decode to the
// same labeled markers.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

#include "fuzz_input.h"
#include "proto/wire/natnet_packet.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace natnet = facerelay::wire::natnet;
  if (size == 0) return 0;
  static const natnet::Version kVersions[] = {
      {3, 0, 0, 0}, {3, 1, 0, 0}, {4, 0, 0, 0}, {4, 1, 0, 0}};
  const natnet::Version version = kVersions[data[0] % 4];
  const std::string_view datagram = facerelay::fuzz::bytes_of(data + 1, size - 1);
  natnet::Packet packet;
  if (natnet::decode_packet(datagram, packet) != natnet::DecodeStatus::kOk) return 0;
  switch (packet.id) {
    case natnet::MessageId::kServerInfo: {
      natnet::ServerInfo info;
      natnet::decode_server_info(packet.payload, info);
      break;
    }
    case natnet::MessageId::kModelDef: {
      natnet::ModelDefinitions definitions;
      natnet::decode_model_definitions(packet.payload, version, definitions);
      break;
    }
    case natnet::MessageId::kConnect: {
      natnet::Version requested;
      natnet::decode_connect(packet.payload, requested);
      break;
    }
    default: {
      natnet::FrameOfData frame;
      if (natnet::decode_frame_of_data(packet.payload, version, frame) != natnet::DecodeStatus::kOk)
        break;
      if (frame.labeled_markers.size() > 2000 || frame.marker_sets.size() > 100) break;
      std::string again;
      try {
        again = natnet::encode_frame_of_data(frame, version);
      } catch (const std::length_error&) {
        break;  // a frame of more than 64 KiB, possible from large marker sets
      }
      natnet::Packet repacked;
      natnet::FrameOfData copy;
      if (natnet::decode_packet(again, repacked) != natnet::DecodeStatus::kOk ||
          natnet::decode_frame_of_data(repacked.payload, version, copy) !=
              natnet::DecodeStatus::kOk ||
          copy.labeled_markers.size() != frame.labeled_markers.size() ||
          copy.frame_number != frame.frame_number) {
        std::abort();
      }
      for (std::size_t i = 0; i < frame.labeled_markers.size(); ++i) {
        if (std::memcmp(&copy.labeled_markers[i].x_m, &frame.labeled_markers[i].x_m, 12) != 0 ||
            copy.labeled_markers[i].id != frame.labeled_markers[i].id)
          std::abort();
      }
      break;
    }
  }
  return 0;
}
