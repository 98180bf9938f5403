// facerelay-sub: a subscriber of facerelayd that measures what it receives. Looks its
// rigs up by name or id, subscribes in float32 or delta-int16, checks each rig's
// sequence numbers for continuity, and prints every second, per rig, the frame rate, the
// frames missed (sequence gaps) and the end-to-end latency percentiles: from the frame's
// capture timestamp (CLOCK_REALTIME of the source) to the moment the whole vertex buffer
// is decoded here (same host, same clock). Stops after --frames, --duration, an idle
// stream or SIGINT, and prints a summary (also as JSON with --json). Can write the
// received frames as OBJ or PLY meshes, and all of them as an FRVC vertex cache.
//
// Exit status: 0 on success, 1 when the daemon or a file fails or --frames was not
// reached, 2 on a usage error.

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

#include "clients/common/command_line.h"
#include "clients/lib/client.h"
#include "clients/lib/drive_applier.h"
#ifdef FACERELAY_HAS_NATS
#include "clients/lib/nats_client.h"
#endif
#include "clients/lib/rig_mesh.h"
#include "core/drawable_mesh.h"
#include "core/errors.h"
#include "core/mesh.h"
#include "core/obj.h"
#include "core/ply.h"
#include "core/vertex_cache.h"

namespace {

using facerelay::cli::Options;
using facerelay::cli::parse_count;
using facerelay::cli::parse_number;
using facerelay::cli::parse_options;
using facerelay::cli::parse_seconds;
using facerelay::cli::UsageError;

namespace fs = std::filesystem;
namespace v1 = facerelay::v1;
namespace client = facerelay::client;
using Clock = std::chrono::steady_clock;

constexpr const char* kUsage = R"(usage:
  facerelay-sub --rig NAME|ID [--rig ...] [options]

options (defaults in brackets):
  --connect HOST:PORT     the daemon's TCP port [127.0.0.1:7401]
  --nats URL              subscribe through the NATS server URL instead (a facerelayd
                          started with --nats URL): the rig's subject
                          facerelay.v1.rig.<name>.frames.<encoding>, control requests on
                          facerelay.v1.control; not with --connect, --decimation,
                          --frames-in-flight, --receive-buffer, --control-token-file,
                          nor --write-obj/--write-ply without --mesh
  --rig NAME|ID           a rig to subscribe to, by name or id; repeatable
  --wait S                wait up to S seconds for the rigs to be registered [0]
  --encoding E            float32, int16 (delta-quantized) or drive (the rig's kernel
                          inputs, applied here to the rig file fetched from the daemon:
                          the float32 vertices) [float32]
  --decimation N          receive every N-th frame [1]
  --frames-in-flight N    flow control: at most N frames per rig sent and not yet
                          acknowledged, each acknowledged once handled (written); the
                          daemon keeps the newest meanwhile (1-64; 0: none) [0]
  --frames N              stop once every rig received N frames
  --duration S            stop after S seconds
  --idle-timeout S        stop when no frame came for S seconds [none]
  --json FILE             write the summary as JSON: per rig frames, gaps, missing,
                          p50_us, p99_us, p999_us, fps, server_dropped (TCP) or
                          nats_dropped (frames this client's full inbox dropped)
  --write-obj DIR         write received frames as DIR/<rig>_<NNNNNN>.obj, with the
                          rig's triangles, UVs, normals and parts (usemtl) from the
                          daemon (GetRigMesh; vertices only for a rig built before
                          rig file version 5)
  --write-ply DIR         write received frames as DIR/<rig>_<NNNNNN>.ply (triangles)
  --every N               with --write-obj/--write-ply: every N-th received frame [1]
  --mesh M.obj            take the faces from M.obj instead of the daemon [the daemon's]
  --frvc OUT              write every received frame to the FRVC vertex cache OUT, put in
                          place when the subscriber stops; with several rigs, one file per
                          rig: OUT's stem + "_<rig>" + extension
  --name NAME             client name the daemon shows [facerelay-sub <pid>]
  --receive-buffer BYTES  SO_RCVBUF of the connection [system default]
  --control-token-file F  send the token in F (Hello.control_token): a daemon with
                          --control-token-file serves subscribe requests only so
  --quiet                 no per-second lines
)";

volatile sig_atomic_t g_stop = 0;
extern "C" void on_signal(int) { g_stop = 1; }

/// The q-quantile (nearest rank) of `sorted`, 0 when empty.
double quantile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return 0.0;
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(sorted.size())));
  return sorted[std::clamp<std::size_t>(rank, 1, sorted.size()) - 1];
}

struct Percentiles {
  double p50 = 0.0, p99 = 0.0, p999 = 0.0;
};

Percentiles percentiles(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  return {quantile(values, 0.5), quantile(values, 0.99), quantile(values, 0.999)};
}

/// What is measured for one subscribed rig.
struct RigState {
  v1::RigInfo info;
  std::uint64_t frames = 0;
  std::uint64_t gaps = 0;          ///< discontinuities: a sequence beyond the expected one
  std::uint64_t missing = 0;       ///< frames skipped by the gaps
  std::uint64_t out_of_order = 0;  ///< a sequence at or below the previous one
  std::optional<std::uint64_t> last_sequence;
  std::vector<double> latencies_us;  ///< every frame's
  /// Every frame's latency split at the daemon's `publish_time_ns`: capture to publish
  /// (the source's send, ingest, apply and encode) and publish to decoded (the daemon's
  /// queue and write, the network, this process's read and decode).
  std::vector<double> to_publish_us, from_publish_us;
  std::size_t window_start = 0;  ///< first latency of the current report window
  std::uint64_t window_missing = 0;
  Clock::time_point first_at, last_at;
  std::unique_ptr<facerelay::VertexCacheWriter> frvc;  ///< --frvc: in place at the end
  std::string file_name;  ///< for written meshes: the rig's name, or its id
  /// For written meshes without --mesh: the rig's drawable mesh (GetRigMesh), and its
  /// triangles as faces for PLY; empty for a rig without one (vertices only).
  std::optional<facerelay::DrawableMesh> drawable;
  facerelay::PolygonMesh triangles;
  /// --encoding drive: the rig's kernel, from its rig file (get_rig_file).
  std::optional<client::DriveApplier> drive;
};

/// How facerelay-sub names an encoding (--encoding, its lines and its JSON).
const char* encoding_label(v1::VertexEncoding encoding) {
  switch (encoding) {
    case v1::VERTEX_ENCODING_DELTA_INT16:
      return "int16";
    case v1::VERTEX_ENCODING_DRIVE:
      return "drive";
    default:
      return "float32";
  }
}

/// The daemon's drawable mesh of `state`'s rig, or nothing (with a note) when the rig's
/// file predates it or the daemon does not serve meshes.
void fetch_drawable_mesh(client::Client& sub, RigState& state) {
  try {
    client::RigMesh m = client::get_rig_mesh(sub, state.info.rig_id());
    for (std::size_t t = 0; t < m.mesh.triangle_count(); ++t) {
      const int corners[3] = {static_cast<int>(m.mesh.triangles[3 * t]),
                              static_cast<int>(m.mesh.triangles[3 * t + 1]),
                              static_cast<int>(m.mesh.triangles[3 * t + 2])};
      state.triangles.add_face(corners);
    }
    std::printf("facerelay-sub: rig %u '%s' mesh: %s\n", state.info.rig_id(),
                state.info.name().c_str(), facerelay::drawable_mesh_summary(m.mesh, 4).c_str());
    state.drawable = std::move(m.mesh);
  } catch (const client::RequestError& e) {
    // A rig built before rig file version 5, or a daemon without get_rig_mesh.
    if (e.status() != v1::STATUS_CODE_FAILED_PRECONDITION &&
        e.status() != v1::STATUS_CODE_UNIMPLEMENTED)
      throw;
    std::fprintf(stderr, "facerelay-sub: %s; writing its vertices only\n",
                 e.server_message().c_str());
  }
}

fs::path per_rig_path(const fs::path& out, const std::string& rig, std::size_t rig_count) {
  if (rig_count == 1) return out;
  return out.parent_path() / (out.stem().string() + "_" + rig + out.extension().string());
}

int run(const std::vector<std::string>& args) {
  const Options options = parse_options(
      args,
      {"--connect", "--wait", "--encoding", "--decimation", "--frames-in-flight", "--frames",
       "--duration", "--idle-timeout", "--json", "--write-obj", "--write-ply", "--every", "--mesh",
       "--frvc", "--name", "--receive-buffer", "--control-token-file", "--nats"},
      {"--rig"}, {"--quiet"});
  if (!options.values.count("--rig")) throw UsageError("give at least one --rig NAME|ID");
  const std::vector<std::string>& wanted = options.values.at("--rig");
  client::ConnectOptions connect;
  if (options.has("--connect")) {
    try {
      std::tie(connect.host, connect.port) = client::parse_host_port(options.value("--connect"));
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("option --connect: ") + e.what());
    }
  }
  connect.client_name = options.has("--name") ? options.value("--name")
                                              : "facerelay-sub " + std::to_string(::getpid());
  if (options.has("--control-token-file"))
    connect.control_token = client::read_control_token(options.value("--control-token-file"));
  if (options.has("--receive-buffer"))
    connect.receive_buffer_bytes =
        static_cast<int>(parse_count("--receive-buffer", options.value("--receive-buffer")));
  v1::VertexEncoding encoding = v1::VERTEX_ENCODING_FLOAT32;
  if (options.has("--encoding")) {
    const std::string& e = options.value("--encoding");
    if (e == "int16") {
      encoding = v1::VERTEX_ENCODING_DELTA_INT16;
    } else if (e == "drive") {
      encoding = v1::VERTEX_ENCODING_DRIVE;
    } else if (e != "float32") {
      throw UsageError("option --encoding takes float32, int16 or drive, got '" + e + "'");
    }
  }
  const std::uint64_t decimation =
      options.has("--decimation")
          ? std::max<std::uint64_t>(1, parse_count("--decimation", options.value("--decimation")))
          : 1;
  const std::uint64_t frames_in_flight =
      options.has("--frames-in-flight")
          ? parse_count("--frames-in-flight", options.value("--frames-in-flight"))
          : 0;
  if (frames_in_flight > 64)
    throw UsageError("option --frames-in-flight takes 0 to 64, got " +
                     std::to_string(frames_in_flight));
  // 0 frames and infinite seconds: no such limit.
  const std::uint64_t frames_wanted =
      options.has("--frames") ? parse_count("--frames", options.value("--frames")) : 0;
  if (options.has("--frames") && frames_wanted == 0)
    throw UsageError("option --frames needs at least 1");
  constexpr double kForever = std::numeric_limits<double>::infinity();
  const double duration_s = options.has("--duration")
                                ? parse_seconds("--duration", options.value("--duration"))
                                : kForever;
  const double idle_s = options.has("--idle-timeout")
                            ? parse_seconds("--idle-timeout", options.value("--idle-timeout"))
                            : kForever;
  const double wait_s =
      options.has("--wait") ? parse_seconds("--wait", options.value("--wait")) : 0.0;
  if (options.has("--write-obj") && options.has("--write-ply"))
    throw UsageError("--write-obj and --write-ply exclude each other");
  const bool writes_meshes = options.has("--write-obj") || options.has("--write-ply");
  const fs::path mesh_dir = options.has("--write-obj")   ? fs::path(options.value("--write-obj"))
                            : options.has("--write-ply") ? fs::path(options.value("--write-ply"))
                                                         : fs::path();
  const std::uint64_t every =
      options.has("--every") ? parse_count("--every", options.value("--every")) : 1;
  if (every == 0) throw UsageError("option --every needs N of at least 1");
  if ((options.has("--every") || options.has("--mesh")) && !writes_meshes)
    throw UsageError("--every and --mesh go with --write-obj or --write-ply");
  const bool is_quiet = options.has("--quiet");
  const bool is_nats = options.has("--nats");
  if (is_nats) {
    for (const char* tcp_only : {"--connect", "--decimation", "--frames-in-flight",
                                 "--receive-buffer", "--control-token-file"}) {
      if (options.has(tcp_only))
        throw UsageError(std::string(tcp_only) + " is for TCP, not --nats");
    }
    if (writes_meshes && !options.has("--mesh"))
      throw UsageError("--write-obj/--write-ply over --nats need --mesh M.obj for the faces");
  }
  const std::string peer = is_nats ? options.value("--nats") : client::peer_name(connect);

  // The rest works on either client: a Client over TCP, a NatsClient over NATS.
  const auto measure = [&](auto& sub) -> int {
    constexpr bool kIsTcp = std::is_same_v<std::decay_t<decltype(sub)>, client::Client>;
    // The rigs, by name or id; with --wait, until they are registered.
    std::map<std::uint32_t, RigState> rigs;
    const Clock::time_point wait_until = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                            std::chrono::duration<double>(wait_s));
    for (const std::string& name : wanted) {
      std::optional<v1::RigInfo> info;
      while (!(info = sub.find_rig(name)) && Clock::now() < wait_until && !g_stop)
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      if (!info) {
        throw client::ClientError("facerelay-sub: no rig '" + name + "' on " + peer);
      }
      RigState& state = rigs[info->rig_id()];
      state.info = *info;
      state.file_name = info->name().empty() ? std::to_string(info->rig_id()) : info->name();
    }

    facerelay::PolygonMesh mesh;
    if (options.has("--mesh")) {
      mesh = facerelay::read_obj(options.value("--mesh"));
      for (const auto& [id, state] : rigs) {
        if (mesh.vertex_count() != state.info.vertex_count()) {
          throw facerelay::InvalidInputError("facerelay-sub: mesh '" + options.value("--mesh") +
                                             "' has " + std::to_string(mesh.vertex_count()) +
                                             " vertices, rig '" + state.info.name() + "' " +
                                             std::to_string(state.info.vertex_count()));
        }
      }
    }
    if constexpr (kIsTcp) {
      if (writes_meshes && !options.has("--mesh")) {
        for (auto& [id, state] : rigs) fetch_drawable_mesh(sub, state);
      }
    }
    if (writes_meshes) fs::create_directories(mesh_dir);
    if (options.has("--frvc")) {
      const fs::path out = options.value("--frvc");
      if (out.has_parent_path()) fs::create_directories(out.parent_path());
      for (auto& [id, state] : rigs) {
        state.frvc = std::make_unique<facerelay::VertexCacheWriter>(
            per_rig_path(out, state.file_name, rigs.size()), state.info.vertex_count());
      }
    }

    struct sigaction action {};
    action.sa_handler = on_signal;
    sigemptyset(&action.sa_mask);
    ::sigaction(SIGINT, &action, nullptr);
    ::sigaction(SIGTERM, &action, nullptr);

    if (encoding == v1::VERTEX_ENCODING_DRIVE) {
      for (auto& [id, state] : rigs) state.drive.emplace(client::fetch_drive_applier(sub, id));
    }
    std::vector<std::uint32_t> ids;
    for (const auto& [id, state] : rigs) ids.push_back(id);
    if constexpr (kIsTcp) {
      sub.subscribe(ids, encoding, static_cast<std::uint32_t>(decimation),
                    static_cast<std::uint32_t>(frames_in_flight));
    } else {
      for (const auto& [id, state] : rigs) sub.subscribe(state.info, encoding);
    }
    std::printf("facerelay-sub: subscribed to");
    for (const auto& [id, state] : rigs)
      std::printf(" rig %u '%s' (%u vertices)", id, state.info.name().c_str(),
                  state.info.vertex_count());
    std::printf(
        " on %s, %s, decimation %llu, frames in flight %s\n", peer.c_str(),
        encoding == v1::VERTEX_ENCODING_DELTA_INT16 ? "delta-int16" : encoding_label(encoding),
        static_cast<unsigned long long>(decimation),
        frames_in_flight == 0 ? "unlimited" : std::to_string(frames_in_flight).c_str());

    const Clock::time_point start = Clock::now();
    Clock::time_point next_report = start + std::chrono::seconds(1);
    Clock::time_point last_frame_at = start;
    std::string stop_reason = "interrupted";
    client::ReceivedFrame received;
    facerelay::PolygonMesh out_mesh = mesh;
    bool is_done = false;
    while (!is_done) {
      if (g_stop) break;
      const Clock::time_point now = Clock::now();
      if (now - start >= std::chrono::duration<double>(duration_s)) {
        stop_reason = "duration";
        break;
      }
      if (now - last_frame_at >= std::chrono::duration<double>(idle_s)) {
        stop_reason = "idle";
        break;
      }
      if (now >= next_report) {
        if (!is_quiet) {
          for (auto& [id, s] : rigs) {
            const std::vector<double> window(
                s.latencies_us.begin() + static_cast<std::ptrdiff_t>(s.window_start),
                s.latencies_us.end());
            const Percentiles p = percentiles(window);
            std::printf(
                "%7.1f s  rig %u '%s': %zu frames/s, %llu dropped, latency p50 %.0f us p99 %.0f us "
                "p99.9 %.0f us\n",
                std::chrono::duration<double>(now - start).count(), id, s.info.name().c_str(),
                window.size(), static_cast<unsigned long long>(s.window_missing), p.p50, p.p99,
                p.p999);
            s.window_start = s.latencies_us.size();
            s.window_missing = 0;
          }
        }
        next_report += std::chrono::seconds(1);
        if (next_report < now) next_report = now + std::chrono::seconds(1);
      }
      const auto timeout = std::clamp(
          std::chrono::duration_cast<std::chrono::milliseconds>(next_report - Clock::now()),
          std::chrono::milliseconds(0), std::chrono::milliseconds(200));
      if (!sub.receive_frame(received, timeout)) continue;
      const v1::VertexFrame& m = received.message;
      const auto found = rigs.find(m.rig_id());
      if (found == rigs.end()) continue;
      RigState& s = found->second;
      if (m.encoding() == v1::VERTEX_ENCODING_DRIVE) {
        if (!s.drive)
          throw client::ProtocolError("facerelay-sub: a drive frame of an unfetched rig");
        s.drive->apply(m, received.positions);
        received.decoded_time_ns = client::realtime_ns();
      }
      const Clock::time_point at = Clock::now();
      last_frame_at = at;
      const double latency_us = (static_cast<double>(received.decoded_time_ns) -
                                 static_cast<double>(m.capture_time_ns())) /
                                1e3;
      s.latencies_us.push_back(latency_us);
      s.to_publish_us.push_back(
          (static_cast<double>(m.publish_time_ns()) - static_cast<double>(m.capture_time_ns())) /
          1e3);
      s.from_publish_us.push_back((static_cast<double>(received.decoded_time_ns) -
                                   static_cast<double>(m.publish_time_ns())) /
                                  1e3);
      if (s.frames == 0) s.first_at = at;
      s.last_at = at;
      if (s.last_sequence) {
        const std::uint64_t expected = *s.last_sequence + decimation;
        if (m.sequence() > expected) {
          ++s.gaps;
          const std::uint64_t skipped = (m.sequence() - expected) / decimation;
          s.missing += skipped;
          s.window_missing += skipped;
        } else if (m.sequence() < expected) {
          ++s.out_of_order;
        }
      }
      s.last_sequence = m.sequence();
      if (s.frvc) s.frvc->append(received.positions);
      if (writes_meshes && s.frames % every == 0) {
        out_mesh.V.resize(static_cast<Eigen::Index>(m.vertex_count()), 3);
        for (Eigen::Index v = 0; v < out_mesh.V.rows(); ++v) {
          for (int c = 0; c < 3; ++c)
            out_mesh.V(v, c) = received.positions[static_cast<std::size_t>(3 * v + c)];
        }
        char name[64];
        std::snprintf(name, sizeof name, "_%06llu", static_cast<unsigned long long>(s.frames));
        if (s.drawable && options.has("--write-obj")) {
          facerelay::write_obj(mesh_dir / (s.file_name + name + ".obj"), out_mesh.V, *s.drawable);
        } else if (options.has("--write-obj")) {
          facerelay::write_obj(mesh_dir / (s.file_name + name + ".obj"), out_mesh);
        } else {
          if (s.drawable) {
            out_mesh.corners = s.triangles.corners;
            out_mesh.offsets = s.triangles.offsets;
          }
          facerelay::write_ply(mesh_dir / (s.file_name + name + ".ply"), out_mesh);
        }
      }
      ++s.frames;
      if constexpr (kIsTcp) {
        if (frames_in_flight > 0) sub.acknowledge(m.rig_id());
      }
      if (frames_wanted > 0) {
        is_done = std::all_of(rigs.begin(), rigs.end(),
                              [&](const auto& r) { return r.second.frames >= frames_wanted; });
        if (is_done) stop_reason = "frames";
      }
    }
    const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();

    // What the daemon dropped for this connection (its queue was full).
    // Over NATS, what this client dropped from its own full inbox instead.
    std::optional<std::uint64_t> server_dropped;
    if constexpr (kIsTcp) {
      try {
        const v1::GetStatsResult stats = sub.stats();
        for (const v1::SubscriberStats& s : stats.subscribers()) {
          if (s.client_name() == connect.client_name) server_dropped = s.frames_dropped();
        }
      } catch (const client::ClientError& e) {
        std::fprintf(stderr, "facerelay-sub: no stats: %s\n", e.what());
      }
    }

    nlohmann::json json;
    json["encoding"] = encoding_label(encoding);
    json["decimation"] = decimation;
    json["duration_s"] = elapsed_s;
    json["stopped_by"] = stop_reason;
    if (server_dropped) json["server_dropped"] = *server_dropped;
    if constexpr (!kIsTcp) json["nats_dropped"] = sub.frames_dropped();
    json["transport"] = kIsTcp ? "tcp" : "nats";
    json["rigs"] = nlohmann::json::array();
    bool has_enough = true;
    for (auto& [id, s] : rigs) {
      const Percentiles p = percentiles(s.latencies_us);
      const double span_s = std::chrono::duration<double>(s.last_at - s.first_at).count();
      const double fps =
          s.frames > 1 && span_s > 0.0 ? static_cast<double>(s.frames - 1) / span_s : 0.0;
      std::printf(
          "facerelay-sub: rig %u '%s': %llu frames, %llu gaps (%llu missing, %llu out of order), "
          "%.1f frames/s, latency p50 %.0f us p99 %.0f us p99.9 %.0f us\n",
          id, s.info.name().c_str(), static_cast<unsigned long long>(s.frames),
          static_cast<unsigned long long>(s.gaps), static_cast<unsigned long long>(s.missing),
          static_cast<unsigned long long>(s.out_of_order), fps, p.p50, p.p99, p.p999);
      const Percentiles to_publish = percentiles(s.to_publish_us);
      const Percentiles from_publish = percentiles(s.from_publish_us);
      std::printf(
          "facerelay-sub: rig %u '%s': capture to publish p50 %.0f us p99 %.0f us p99.9 %.0f us, "
          "publish to decoded p50 %.0f us p99 %.0f us p99.9 %.0f us\n",
          id, s.info.name().c_str(), to_publish.p50, to_publish.p99, to_publish.p999,
          from_publish.p50, from_publish.p99, from_publish.p999);
      nlohmann::json r;
      r["rig_id"] = id;
      r["name"] = s.info.name();
      r["vertex_count"] = s.info.vertex_count();
      r["frames"] = s.frames;
      r["gaps"] = s.gaps;
      r["missing"] = s.missing;
      r["out_of_order"] = s.out_of_order;
      r["p50_us"] = p.p50;
      r["p99_us"] = p.p99;
      r["p999_us"] = p.p999;
      r["fps"] = fps;
      r["capture_to_publish"] = {
          {"p50_us", to_publish.p50}, {"p99_us", to_publish.p99}, {"p999_us", to_publish.p999}};
      r["publish_to_decoded"] = {{"p50_us", from_publish.p50},
                                 {"p99_us", from_publish.p99},
                                 {"p999_us", from_publish.p999}};
      if (s.frvc) {
        s.frvc->close(fps);
        r["frvc"] = s.frvc->path().string();
      }
      json["rigs"].push_back(r);
      if (s.frames < frames_wanted) has_enough = false;
    }
    std::printf("facerelay-sub: stopped by %s after %.3f s%s\n", stop_reason.c_str(), elapsed_s,
                server_dropped ? (", the daemon dropped " + std::to_string(*server_dropped) +
                                  " frame(s) for this subscriber")
                                     .c_str()
                               : "");
    if (options.has("--json")) {
      const fs::path out = options.value("--json");
      if (out.has_parent_path()) fs::create_directories(out.parent_path());
      std::ofstream file(out);
      file << json.dump(2) << '\n';
      if (!file) throw facerelay::IoError("facerelay-sub: cannot write '" + out.string() + "'");
    }
    return has_enough ? 0 : 1;
  };
  if (is_nats) {
#ifdef FACERELAY_HAS_NATS
    client::NatsConnectOptions nats;
    nats.url = options.value("--nats");
    nats.client_name = connect.client_name;
    client::NatsClient sub(nats);
    return measure(sub);
#else
    throw UsageError("--nats: this facerelay-sub was built without NATS (libnats-dev)");
#endif
  }
  client::Client sub(connect);
  return measure(sub);
}

}  // namespace

int main(int argc, char** argv) {
  return facerelay::cli::tool_main("facerelay-sub", kUsage, argc, argv, run);
}
