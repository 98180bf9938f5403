// fuzz_seeds OUT_DIR: writes the seed corpus of every fuzz target, made from the real
// files in data/ (small excerpts, rewritten by the project's own writers), into
// OUT_DIR/<target>/. Nothing of it is committed: scripts/fuzz.sh and the test suite's
// replay make it afresh from data/.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "core/c3d.h"
#include "core/errors.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/ply.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "core/rig_file.h"
#include "core/take.h"
#include "core/trc.h"
#include "fuzz_input.h"
#include "proto/facerelay.pb.h"
#include "proto/wire/fragmentation.h"
#include "proto/wire/framing.h"
#include "proto/wire/length_unit.h"
#include "proto/wire/live_link_face_packet.h"
#include "proto/wire/marker_packing.h"
#include "proto/wire/natnet_packet.h"
#include "proto/wire/vertex_encoding.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

const fs::path kData = FACERELAY_DATA_DIR;

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_seed(const fs::path& folder, const std::string& name, const std::string& bytes) {
  fs::create_directories(folder);
  std::ofstream out(folder / name, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) throw IoError("fuzz_seeds: cannot write " + (folder / name).string());
}

/// The first `count` frames of `take`.
Take first_frames(const Take& take, std::size_t count) {
  Take out = take;
  count = std::min(count, take.frame_count());
  const auto keep = [count](auto& v, std::size_t per_frame) {
    v.resize(std::min(v.size(), count * per_frame));
  };
  keep(out.timestamps_s, 1);
  keep(out.timecodes, 1);
  keep(out.frame_valid, 1);
  keep(out.positions, take.marker_count());
  keep(out.valid, take.marker_count());
  keep(out.channels, take.channel_count());
  return out;
}

/// The first `faces` faces of `mesh` with the vertices they use, renumbered.
PolygonMesh first_faces(const PolygonMesh& mesh, std::size_t faces) {
  std::vector<int> new_index(mesh.vertex_count(), -1);
  std::vector<int> used;
  PolygonMesh out;
  std::vector<int> corners;
  for (std::size_t f = 0; f < std::min(faces, mesh.face_count()); ++f) {
    corners.clear();
    for (const int v : mesh.face(f)) {
      if (new_index[v] < 0) {
        new_index[v] = static_cast<int>(used.size());
        used.push_back(v);
      }
      corners.push_back(new_index[v]);
    }
    out.add_face(corners);
  }
  out.V.resize(static_cast<Eigen::Index>(used.size()), 3);
  for (std::size_t i = 0; i < used.size(); ++i) out.V.row(i) = mesh.V.row(used[i]);
  return out;
}

/// The start of a text file, cut after the last line break within `bytes`.
std::string text_head(const fs::path& path, std::size_t bytes) {
  std::string text = read_file(path).substr(0, bytes);
  const std::size_t end = text.rfind('\n');
  if (end != std::string::npos) text.resize(end + 1);
  return text;
}

/// A take's frames as MarkerFrames of source 7, positions as float32.
std::vector<v1::MarkerFrame> marker_frames(const Take& take, std::size_t count) {
  std::vector<v1::MarkerFrame> frames;
  for (std::size_t f = 0; f < std::min(count, take.frame_count()); ++f) {
    std::vector<float> positions;
    std::vector<std::uint8_t> valid;
    for (std::size_t m = 0; m < take.marker_count(); ++m) {
      for (int a = 0; a < 3; ++a) positions.push_back(static_cast<float>(take.position(f, m)[a]));
      valid.push_back(take.is_valid(f, m) ? 1 : 0);
    }
    v1::MarkerFrame& frame = frames.emplace_back();
    frame.set_source_id(7);
    frame.set_description_revision(1);
    frame.set_sequence(f + 1);
    frame.set_capture_time_ns(1'000'000'000ull + f * 8'333'333ull);
    wire::pack_markers(positions, valid, frame);
  }
  if (!frames.empty()) {  // one frame with a NaN marker, and one marker far away
    v1::MarkerFrame odd = frames.back();
    std::string positions = odd.positions();
    const float nan = std::numeric_limits<float>::quiet_NaN(), far = 1e30f;
    std::copy_n(reinterpret_cast<const char*>(&nan), 4, positions.begin());
    if (positions.size() >= 16)
      std::copy_n(reinterpret_cast<const char*>(&far), 4, positions.begin() + 12);
    odd.set_positions(positions);
    odd.set_sequence(odd.sequence() + 1);
    frames.push_back(odd);
  }
  return frames;
}

v1::StreamDescription description_of(const Take& take) {
  v1::StreamDescription description;
  description.set_source_id(7);
  description.set_revision(1);
  description.set_source_name("fuzz seed");
  for (const std::string& name : take.marker_names) description.add_marker_names(name);
  description.set_unit(wire::length_unit(take.units));
  description.set_frame_rate_hz(take.rate_hz);
  return description;
}

std::string serialized(const google::protobuf::MessageLite& message) {
  std::string out;
  message.SerializeToString(&out);
  return out;
}

/// `datagrams` as one Chunks input.
std::string chunked(const std::vector<std::string>& datagrams) {
  std::string out;
  for (const std::string& d : datagrams) fuzz::append_chunk(d, out);
  return out;
}

void write_take_seeds(const fs::path& out) {
  const Take c3d = first_frames(read_c3d(kData / "c3d/Eb015pi.c3d"), 4);
  fs::create_directories(out / "c3d");
  write_c3d(out / "c3d/float.c3d", c3d);
  C3dWriteOptions integer;
  integer.is_float = false;
  integer.integer_scale = 0.1;  // the take spans about 2 m in mm: 16-bit steps of 0.1 mm
  write_c3d(out / "c3d/integer.c3d", c3d, integer);
  C3dWriteOptions dec;
  dec.processor = C3dProcessor::Dec;
  write_c3d(out / "c3d/dec.c3d", c3d, dec);
  // A real file's header and parameter section, cut before most of its frames.
  write_seed(out / "c3d", "Eb015pr_head.c3d", read_file(kData / "c3d/Eb015pr.c3d").substr(0, 8192));

  const Take trc = first_frames(read_trc(kData / "takes/optical/animface_jaw.trc"), 4);
  fs::create_directories(out / "trc");
  write_trc(out / "trc/animface_jaw.trc", trc);
  write_seed(out / "trc", "animface_cheeks_head.trc",
             text_head(kData / "takes/optical/animface_cheeks.trc", 6000));

  const fs::path csv_path = kData / "takes/arkit/alex_rom_3.csv";
  fs::create_directories(out / "live_link_csv");
  write_live_link_csv(out / "live_link_csv/alex_rom_3.csv",
                      first_frames(read_live_link_csv(csv_path), 4));
  write_seed(out / "live_link_csv", "alex_rom_3_head.csv", text_head(csv_path, 4000));

  // Live Link Face datagrams of the take's first rows, as the app sends them, and a
  // header-only one (no face tracked).
  const Take live_link = first_frames(read_live_link_csv(csv_path), 3);
  for (std::size_t f = 0; f < live_link.frame_count(); ++f) {
    wire::LiveLinkFacePacket packet;
    packet.device_id = "7A1B2C3D-0000-4000-8000-0123456789AB";
    packet.subject_name = "iPhone";
    const Timecode& tc = *live_link.timecodes[f];
    packet.frame_number =
        ((tc.hours * 60 + tc.minutes) * 60 + tc.seconds) * tc.base_rate + tc.frames;
    packet.subframe = static_cast<float>(tc.subframe);
    packet.rate_numerator = tc.base_rate;
    const auto& names = wire::live_link_face_curve_names();
    for (std::size_t i = 0; i < names.size(); ++i) {
      const int c = live_link.channel_index(std::string(names[i]));
      packet.curves[i] = static_cast<float>(live_link.channel(f, static_cast<std::size_t>(c)));
    }
    std::string bytes;
    wire::encode_live_link_face(packet, bytes);
    write_seed(out / "live_link_face", "row_" + std::to_string(f), bytes);
    if (f == 0) {
      packet.has_curves = false;
      bytes.clear();
      wire::encode_live_link_face(packet, bytes);
      write_seed(out / "live_link_face", "header_only", bytes);
    }
  }

  // Marker frames, UDP datagrams and ingest from the TRC take (41 markers, cm).
  const std::vector<v1::MarkerFrame> frames = marker_frames(trc, 4);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    write_seed(out / "marker_frame", "frame_" + std::to_string(i), serialized(frames[i]));
  }
  v1::Datagram description;
  *description.mutable_stream_description() = description_of(trc);
  std::vector<std::string> ingest{serialized(description)};
  std::vector<std::string> fragments;
  wire::SplitOptions small;
  small.max_datagram_size = 200;  // frames of 41 markers fit 1,400 bytes; these are split
  for (std::size_t i = 0; i < frames.size(); ++i) {
    v1::Datagram datagram;
    *datagram.mutable_marker_frame() = frames[i];
    if (i % 2 == 0) {
      ingest.push_back(serialized(datagram));
    } else {
      const auto split =
          wire::split_datagram(serialized(datagram), 7, static_cast<std::uint32_t>(i), small);
      ingest.insert(ingest.end(), split.begin(), split.end());
      fragments.insert(fragments.end(), split.begin(), split.end());
    }
  }
  write_seed(out / "ingest_datagram", "description_and_frames", chunked(ingest));
  write_seed(out / "udp_reassembly", "in_order", chunked(fragments));
  std::vector<std::string> shuffled(fragments.rbegin(), fragments.rend());
  if (!shuffled.empty()) shuffled.push_back(shuffled.front());  // a duplicate
  write_seed(out / "udp_reassembly", "reversed_with_duplicate", chunked(shuffled));
}

void write_mesh_seeds(const fs::path& out) {
  const fs::path obj_path = kData / "ict-facekit/identities/target_a.obj";
  const PolygonMesh mesh = read_obj(obj_path);
  const PolygonMesh small = first_faces(mesh, 24);
  fs::create_directories(out / "obj");
  write_obj(out / "obj/small.obj", small);
  write_seed(out / "obj", "target_a_head.obj", text_head(obj_path, 4000));

  fs::create_directories(out / "ply");
  write_ply(out / "ply/small.ply", small);
  VertexColours colours(static_cast<Eigen::Index>(small.vertex_count()), 3);
  colours.setConstant(200);
  write_ply(out / "ply/small_coloured.ply", small, colours);
  write_seed(out / "ply", "ascii.ply",
             "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
             "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
             "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");

  // Vertex frames of the small mesh, float32 and delta-int16 from a rest of all ones (the
  // targets' rest pose).
  std::vector<float> positions;
  for (std::size_t v = 0; v < small.vertex_count(); ++v) {
    for (int a = 0; a < 3; ++a) positions.push_back(static_cast<float>(small.V(v, a)));
  }
  const std::size_t count = small.vertex_count();
  v1::VertexFrame frame;
  frame.set_rig_id(1);
  frame.set_sequence(1);
  frame.set_vertex_count(static_cast<std::uint32_t>(count));
  std::string payload(wire::float32_payload_size(count), '\0');
  wire::encode_float32(positions,
                       std::as_writable_bytes(std::span(payload.data(), payload.size())));
  frame.set_encoding(v1::VERTEX_ENCODING_FLOAT32);
  frame.set_payload(payload);
  write_seed(out / "vertex_float32", "small", serialized(frame));
  const std::vector<float> rest(positions.size(), 1.0f);
  payload.assign(wire::delta_int16_payload_size(count), '\0');
  const wire::DeltaInt16Encoding encoding = wire::encode_delta_int16(
      positions, rest, std::as_writable_bytes(std::span(payload.data(), payload.size())));
  frame.set_encoding(v1::VERTEX_ENCODING_DELTA_INT16);
  frame.set_scale(encoding.scale);
  frame.set_payload(payload);
  write_seed(out / "vertex_delta_int16", "small", serialized(frame));

  // The TCP stream: a client's Hello and requests, a small upload, the daemon's frame.
  std::string stream;
  v1::Envelope envelope;
  envelope.mutable_hello()->set_protocol_version(1);
  envelope.mutable_hello()->set_client_name("fuzz");
  envelope.mutable_hello()->set_control_token("token");
  wire::append_delimited(envelope, stream);
  envelope.Clear();
  envelope.mutable_request()->set_request_id(1);
  envelope.mutable_request()->mutable_register_rig()->set_name("small");
  envelope.mutable_request()->mutable_register_rig()->mutable_upload()->set_rig_file(
      "FRRG....GRRF");
  wire::append_delimited(envelope, stream);
  envelope.Clear();
  envelope.mutable_request()->set_request_id(2);
  envelope.mutable_request()->mutable_subscribe()->add_rig_ids(1);
  envelope.mutable_request()->mutable_subscribe()->set_decimation(2);
  wire::append_delimited(envelope, stream);
  envelope.Clear();
  *envelope.mutable_vertex_frame() = frame;
  wire::append_delimited(envelope, stream);
  std::string one_chunk, small_chunks;
  fuzz::append_chunk(stream, one_chunk);
  for (std::size_t at = 0; at < stream.size(); at += 7) {
    fuzz::append_chunk(std::string_view(stream).substr(at, 7), small_chunks);
  }
  write_seed(out / "envelope_framing", "one_chunk", one_chunk);
  write_seed(out / "envelope_framing", "seven_byte_chunks", small_chunks);
}

void write_layout_and_rig_seeds(const fs::path& out) {
  for (const char* name : {"ict39.json", "animface41.json"}) {
    write_seed(out / "marker_layout", name, read_file(kData / "ict-facekit/markers" / name));
  }
  // The rig target's input is a 0x00 and a rig file's payload (fuzz_rig_file.cpp): the
  // ICT target_a rig on the ict39 layout, without example correction.
  const PolygonMesh target = read_obj(kData / "ict-facekit/identities/target_a.obj");
  const MarkerLayout layout = read_marker_layout(kData / "ict-facekit/markers/ict39.json");
  const RigBuildOptions options = ict_rig_build_options();
  const BuildResult build = build_weights(target, layout, options);
  const Rig rig = make_rig(target, layout, build, "target_a", rig_build_options_summary(options));
  const fs::path rig_path = out / "target_a.rig.tmp";
  write_rig(rig_path, rig);
  const std::string file = read_file(rig_path);
  fs::remove(rig_path);
  constexpr std::size_t kHeader = 16, kTrailer = 8;
  write_seed(out / "rig_file", "target_a",
             std::string(1, '\0') + file.substr(kHeader, file.size() - kHeader - kTrailer));
  write_seed(out / "rig_file", "target_a_raw_head", std::string(1, '\x80') + file.substr(0, 4096));
}

}  // namespace
}  // namespace facerelay

namespace facerelay {
namespace {

// NatNet packets of the TRC take's first frames in each version (the first byte picks
// it, fuzz_natnet_packet.cpp), its model definitions and a server description.
void write_natnet_seeds(const fs::path& out) {
  namespace natnet = wire::natnet;
  const Take trc = first_frames(read_trc(kData / "takes/optical/animface_jaw.trc"), 2);
  const natnet::Version versions[] = {{3, 0, 0, 0}, {3, 1, 0, 0}, {4, 0, 0, 0}, {4, 1, 0, 0}};
  const double to_m = unit_scale(trc.units, Units::Metres);
  for (std::size_t v = 0; v < 4; ++v) {
    const std::string tag(1, static_cast<char>(v));
    const std::string name = std::to_string(versions[v].major) + std::to_string(versions[v].minor);
    for (std::size_t f = 0; f < trc.frame_count(); ++f) {
      natnet::FrameOfData frame;
      frame.frame_number = static_cast<std::int32_t>(f + 1);
      frame.timestamp_s = trc.timestamps_s[f];
      frame.marker_sets.push_back({"face", {}});
      for (std::size_t m = 0; m < trc.marker_count(); ++m) {
        natnet::LabeledMarker marker;
        marker.id = natnet::labeled_marker_id(1, static_cast<std::uint16_t>(m + 1));
        marker.x_m = static_cast<float>(trc.position(f, m).x() * to_m);
        marker.y_m = static_cast<float>(trc.position(f, m).y() * to_m);
        marker.z_m = static_cast<float>(trc.position(f, m).z() * to_m);
        frame.labeled_markers.push_back(marker);
        for (int a = 0; a < 3; ++a) frame.marker_sets[0].second.push_back((&marker.x_m)[a]);
      }
      write_seed(out / "natnet_packet", "frame_" + name + "_" + std::to_string(f),
                 tag + natnet::encode_frame_of_data(frame, versions[v]));
    }
    natnet::ModelDefinitions definitions;
    definitions.marker_sets.push_back({"face", trc.marker_names});
    write_seed(out / "natnet_packet", "model_" + name,
               tag + natnet::encode_model_definitions(definitions, versions[v]));
    natnet::ServerInfo info;
    info.application_name = "Motive";
    info.natnet_version = versions[v];
    write_seed(out / "natnet_packet", "server_" + name, tag + natnet::encode_server_info(info));
  }
}

}  // namespace
}  // namespace facerelay

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: fuzz_seeds OUT_DIR\n";
    return 2;
  }
  try {
    const std::filesystem::path out = argv[1];
    facerelay::write_take_seeds(out);
    facerelay::write_mesh_seeds(out);
    facerelay::write_layout_and_rig_seeds(out);
    facerelay::write_natnet_seeds(out);
  } catch (const std::exception& e) {
    std::cerr << "fuzz_seeds: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
