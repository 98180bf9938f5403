// facerelay-replay: streams a recorded take into facerelayd as a capture source would:
// a C3D or TRC marker take as it is, a Live Link Face CSV through the face kit (the
// markers an optical system would have recorded on the actor, core's synth(), as
// `facerelay-kit synth` makes them), at the recorded rate or faster, looped, over UDP or
// TCP, each frame stamped with the real capture time (CLOCK_REALTIME at send) and the
// take's timecode. Optionally registers rigs, binds the source to them and calibrates the
// actor on a frame of the take first.
//
// Pacing: frame i of loop l is due at start + (l · period + t_i − t_first) / speed on the
// monotonic clock, slept to with absolute deadlines, so lateness never accumulates.
//
// With --natnet the tool is an OptiTrack NatNet server instead (natnet_take_server.h):
// the daemon's NatNet client (--natnet-server) connects to it and is served the take.
//
// Exit status: 0 on success, 1 when a file, the daemon or the network fails, 2 on a
// usage error.

#include <signal.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "clients/common/command_line.h"
#include "clients/lib/client.h"
#include "clients/lib/marker_source.h"
#include "clients/lib/take_frames.h"
#include "clients/replay/live_link_face_replay.h"
#include "clients/replay/natnet_take_server.h"
#include "clients/replay/playback_choices.h"
#include "core/c3d.h"
#include "core/errors.h"
#include "core/face_kit.h"
#include "core/face_model.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/take.h"
#include "core/trc.h"

namespace {

using facerelay::cli::Options;
using facerelay::cli::parse_count;
using facerelay::cli::parse_number;
using facerelay::cli::parse_options;
using facerelay::cli::parse_seconds;
using facerelay::cli::UsageError;
using facerelay::replay::frame_range;
using facerelay::replay::playback_choices;
using facerelay::replay::PlaybackChoices;

namespace fs = std::filesystem;
namespace v1 = facerelay::v1;
namespace client = facerelay::client;
using namespace facerelay;
using Clock = std::chrono::steady_clock;

constexpr const char* kUsage = R"(usage:
  facerelay-replay --take FILE.{c3d,trc,csv} (--udp HOST:PORT | --tcp HOST:PORT) [options]
  facerelay-replay --take FILE.csv --live-link-face HOST:PORT [options]   (see the end)
  facerelay-replay --take FILE.{c3d,trc,csv} --natnet HOST:PORT [options]

streaming (defaults in brackets):
  --take FILE               C3D or TRC marker take, or Live Link Face CSV (through the kit)
  --udp HOST:PORT           send Datagrams to the daemon's UDP port
  --tcp HOST:PORT           send Envelopes on a connection to the daemon's TCP port
  --speed X                 play at X times the recorded rate [1]
  --as-fast-as-possible     no pacing
  --loop                    play the take again and again until SIGINT
  --loops N                 play it N times [1]
  --first-frame N           start at frame N of the take [0]
  --frame-count N           play N frames from there [all]
  --source-id N             the stream's source id [1]
  --source-name S           the stream's name [the take's file name]
  --description-interval S  UDP: send the description again every S seconds [1]
  --quiet                   print the summary line only

OptiTrack NatNet (the daemon connects to this tool with --natnet-server HOST:PORT):
  --natnet HOST:PORT        serve the take as a NatNet server, unicast, on this command
                            port (0: ephemeral; the port is printed); marker k of the take
                            is labeled marker 1 << 16 | (k + 1) of marker set "face"
  --natnet-version X.Y      NatNet version spoken: 3.0, 3.1, 4.0 or 4.1 [4.1]
  --natnet-wait S           seconds to wait for the client's NAT_CONNECT [30]
  --natnet-garbage N        also send N malformed datagrams spread over the stream (short,
                            truncated, wrong count, unknown id, wrong version, random bytes,
                            NaN copies of the last frame)
  --natnet-seed N           seed of the malformed datagrams [1]

Live Link Face CSV takes (as facerelay-kit synth makes markers of them):
  --kit DIR                 the ICT face kit [the shipped data/ict-facekit]
  --layout FILE.json        marker layout [KIT/markers/ict39.json]
  --actor FILE.obj          the actor's identity [KIT/identities/actor.obj]
  --rate HZ                 resample the take at HZ [the take's own frames]
  --noise-mm S              Gaussian marker noise, mm [0]
  --head-motion M           none, take or synthetic [none]
  --dropout-rate R          fraction of marker samples dropped [0]
  --seed N                  seed of noise, dropouts and head motion [1]

control, on a TCP connection before streaming:
  --control HOST:PORT       the daemon's TCP port [the --tcp address]
  --register NAME=RIG       register rig file RIG (a path on the daemon's host) as NAME;
                            repeatable; an already registered NAME is reused
  --upload                  upload the --register files instead of naming their paths
  --bind                    drive the registered rigs from this source
  --calibrate-frame N       calibrate the actor on frame N of the take (sent in the request)
  --control-token-file F    send the token in F (Hello.control_token) on both connections:
                            a daemon with --control-token-file serves requests only so
)";

volatile sig_atomic_t g_stop = 0;
extern "C" void on_signal(int) { g_stop = 1; }

std::pair<std::string, std::uint16_t> host_port(const std::string& option,
                                                const std::string& text) {
  try {
    return client::parse_host_port(text);
  } catch (const std::invalid_argument& e) {
    throw UsageError("option " + option + ": " + e.what());
  }
}

std::string lower_extension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

/// The marker take to replay: read as it is, or made by the face kit from a Live Link
/// Face take.
Take load_take(const Options& options, const fs::path& path, std::string& origin) {
  const std::string ext = lower_extension(path);
  if (ext == ".c3d") {
    origin = "C3D";
    return read_c3d(path);
  }
  if (ext == ".trc") {
    origin = "TRC";
    return read_trc(path);
  }
  if (ext != ".csv") {
    throw InvalidInputError("'" + path.string() + "' is not a take (expected .c3d, .trc or .csv)");
  }
  const fs::path kit = options.has("--kit") ? fs::path(options.value("--kit"))
                                            : fs::path(FACERELAY_DATA_DIR "/ict-facekit");
  const fs::path layout_path =
      options.has("--layout") ? fs::path(options.value("--layout")) : kit / "markers/ict39.json";
  const fs::path actor_path =
      options.has("--actor") ? fs::path(options.value("--actor")) : kit / "identities/actor.obj";
  SynthOptions synth_options;
  if (options.has("--rate")) {
    synth_options.rate_hz = parse_number("--rate", options.value("--rate"));
    if (!(synth_options.rate_hz > 0.0)) throw UsageError("option --rate needs a positive rate");
  }
  if (options.has("--noise-mm"))
    synth_options.noise_mm = parse_number("--noise-mm", options.value("--noise-mm"));
  if (options.has("--dropout-rate"))
    synth_options.dropout_rate = parse_number("--dropout-rate", options.value("--dropout-rate"));
  if (options.has("--seed")) synth_options.seed = parse_count("--seed", options.value("--seed"));
  if (options.has("--head-motion")) {
    const std::string& m = options.value("--head-motion");
    if (m == "none") {
      synth_options.head_motion = HeadMotion::None;
    } else if (m == "take") {
      synth_options.head_motion = HeadMotion::Take;
    } else if (m == "synthetic") {
      synth_options.head_motion = HeadMotion::Synthetic;
    } else {
      throw UsageError("option --head-motion takes none, take or synthetic, got '" + m + "'");
    }
  }
  const FaceModel model(kit);
  const MarkerLayout layout = read_marker_layout(layout_path);
  const Vertices actor = read_obj_vertices(actor_path);
  const Take live_link = read_live_link_csv(path);
  origin = "Live Link Face CSV through the face kit (" + layout.name + ", actor " +
           actor_path.filename().string() + ")";
  return synth(model, layout, actor, live_link, synth_options).markers;
}

timespec to_timespec(Clock::time_point t) {
  const auto ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
  timespec out{};
  out.tv_sec = static_cast<time_t>(ns / 1'000'000'000);
  out.tv_nsec = static_cast<long>(ns % 1'000'000'000);
  return out;
}

/// Sleeps until `deadline` on the monotonic clock (steady_clock is CLOCK_MONOTONIC on
/// Linux); returns early only when a signal asked to stop.
void sleep_until(Clock::time_point deadline) {
  const timespec t = to_timespec(deadline);
  while (!g_stop) {
    const int rc = ::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, nullptr);
    if (rc == 0) return;
    if (rc != EINTR) return;
  }
}

/// Waits until the daemon lists `source_id` among its sources, that is until it holds
/// the source's description, re-describing every 100 ms (UDP may lose it); bounded.
void await_description(client::Client& control, client::MarkerSource& source,
                       const v1::StreamDescription& description) {
  const Clock::time_point deadline = Clock::now() + std::chrono::seconds(3);
  for (;;) {
    const v1::GetStatsResult stats = control.stats();
    for (const v1::SourceStats& s : stats.sources()) {
      if (s.source_id() == description.source_id()) return;
    }
    if (Clock::now() > deadline) {
      throw client::TimeoutError("the daemon did not list source " +
                                 std::to_string(description.source_id()) +
                                 " within 3 s of its description");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    source.describe(description);
  }
}

wire::natnet::Version natnet_version(const std::string& text) {
  for (const wire::natnet::Version v :
       {wire::natnet::Version{3, 0, 0, 0}, {3, 1, 0, 0}, {4, 0, 0, 0}, {4, 1, 0, 0}}) {
    if (text == std::to_string(v.major) + "." + std::to_string(v.minor)) return v;
  }
  throw UsageError("option --natnet-version takes 3.0, 3.1, 4.0 or 4.1, got '" + text + "'");
}

void install_stop_signals() {
  struct sigaction action {};
  action.sa_handler = on_signal;
  sigemptyset(&action.sa_mask);
  ::sigaction(SIGINT, &action, nullptr);
  ::sigaction(SIGTERM, &action, nullptr);
}

/// What --natnet streams, and how.
struct NatnetRun {
  const Take& take;
  replay::NatnetTakeServer& server;
  client::Client* control;  ///< null without --control
  const v1::StreamDescription& description;
  std::uint32_t source_id;
  std::size_t first, end;
  std::uint64_t loops;
  double speed;
  bool is_paced, is_quiet;
  std::optional<std::size_t> calibrate_frame;
  double wait_s = 30.0;
  std::uint64_t garbage = 0;
  std::uint32_t seed = 1;
};

/// Serves the take to the daemon's NatNet client: waits for it, calibrates (the frame is
/// sent in the take's marker order and unit, revision 1: the daemon's mapping must list
/// the take's markers in that order and unit), then sends frames of data at the take's
/// rate, answering the client's requests between frames.
int stream_natnet(const NatnetRun& r) {
  install_stop_signals();
  replay::NatnetTakeServer& server = r.server;
  const Clock::time_point wait_end = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                        std::chrono::duration<double>(r.wait_s));
  while (!g_stop && !server.has_client() && Clock::now() < wait_end) server.poll(100);
  if (!server.has_client()) {
    if (g_stop) return 0;
    throw client::TimeoutError("no NatNet client connected within " + std::to_string(r.wait_s) +
                               " s");
  }
  // The client asks for the model definitions (or, mapping by ids only, sends keep-alives)
  // once it has the server's description: frames before that would be refused.
  const Clock::time_point defined_by = Clock::now() + std::chrono::seconds(3);
  while (!g_stop && server.counters().model_requests + server.counters().keep_alives == 0 &&
         Clock::now() < defined_by)
    server.poll(20);
  if (r.calibrate_frame) {
    // The daemon describes the source once it has the model definitions it asks for.
    const Clock::time_point deadline = Clock::now() + std::chrono::seconds(5);
    for (bool is_listed = false; !is_listed;) {
      server.poll(50);
      const v1::GetStatsResult stats = r.control->stats();
      for (const v1::SourceStats& s : stats.sources())
        is_listed = is_listed || s.source_id() == r.source_id;
      if (!is_listed && Clock::now() > deadline) {
        throw client::TimeoutError("the daemon did not list NatNet source " +
                                   std::to_string(r.source_id) + " within 5 s of connecting");
      }
    }
    v1::MarkerFrame frame;
    client::marker_frame(r.take, *r.calibrate_frame, r.description, 0, client::realtime_ns(),
                         frame);
    const v1::CalibrateActorResult c = r.control->calibrate(r.source_id, frame);
    if (!r.is_quiet)
      std::printf("facerelay-replay: calibrated source %u on frame %zu (%u valid markers)\n",
                  r.source_id, *r.calibrate_frame, c.valid_marker_count());
  }
  const std::size_t count = r.end - r.first;
  const double t_first = r.take.timestamps_s[r.first];
  const double period = r.take.timestamps_s[r.end - 1] - t_first + 1.0 / r.take.rate_hz;
  std::mt19937 random(r.seed);
  std::uint64_t sent = 0, loops_done = 0;
  double max_late_s = 0.0, sum_late_s = 0.0;
  const Clock::time_point start = Clock::now();
  while (!g_stop && (r.loops == 0 || loops_done < r.loops)) {
    for (std::size_t f = r.first; f < r.end && !g_stop; ++f) {
      const double t_s =
          static_cast<double>(loops_done) * period + r.take.timestamps_s[f] - t_first;
      if (r.is_paced) {
        const Clock::time_point due = start + std::chrono::duration_cast<Clock::duration>(
                                                  std::chrono::duration<double>(t_s / r.speed));
        sleep_until(due);
        if (g_stop) break;
        const double late = std::chrono::duration<double>(Clock::now() - due).count();
        max_late_s = std::max(max_late_s, late);
        sum_late_s += late;
      }
      server.poll(0);
      server.send_frame(f, static_cast<std::int32_t>(++sent), t_s);
      // The malformed datagrams, spread evenly after the frames of the first loop.
      const std::uint64_t i = f - r.first;
      if (loops_done == 0) {
        for (std::uint64_t g = i * r.garbage / count; g < (i + 1) * r.garbage / count; ++g)
          server.send_garbage(random);
      }
    }
    if (!g_stop) ++loops_done;
  }
  const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
  const replay::NatnetTakeServerCounters& c = server.counters();
  std::printf(
      "facerelay-replay: sent %llu frames (%llu loop%s%s) in %.3f s: %.1f frames/s (take %g "
      "Hz x %g)",
      static_cast<unsigned long long>(c.frames), static_cast<unsigned long long>(loops_done),
      loops_done == 1 ? "" : "s", g_stop ? ", interrupted" : "", elapsed_s,
      elapsed_s > 0.0 && c.frames > 1 ? static_cast<double>(c.frames) / elapsed_s : 0.0,
      r.take.rate_hz, r.is_paced ? r.speed : 0.0);
  if (r.is_paced && c.frames > 0) {
    std::printf(", lateness mean %.3f ms max %.3f ms",
                1e3 * sum_late_s / static_cast<double>(c.frames), 1e3 * max_late_s);
  }
  std::printf(
      ", natnet port %u: %llu connects, %llu model requests, %llu keep-alives, %llu "
      "malformed datagrams\n",
      server.port(), static_cast<unsigned long long>(c.connects),
      static_cast<unsigned long long>(c.model_requests),
      static_cast<unsigned long long>(c.keep_alives), static_cast<unsigned long long>(c.garbage));
  return 0;
}

int run(const std::vector<std::string>& args) {
  if (replay::wants_live_link_face(args)) {
    struct sigaction action {};
    action.sa_handler = on_signal;
    sigemptyset(&action.sa_mask);
    ::sigaction(SIGINT, &action, nullptr);
    ::sigaction(SIGTERM, &action, nullptr);
    return replay::run_live_link_face(args, g_stop);
  }
  const Options options = parse_options(
      args,
      {"--take",
       "--udp",
       "--tcp",
       "--speed",
       "--loops",
       "--first-frame",
       "--frame-count",
       "--source-id",
       "--source-name",
       "--description-interval",
       "--kit",
       "--layout",
       "--actor",
       "--rate",
       "--noise-mm",
       "--head-motion",
       "--dropout-rate",
       "--seed",
       "--control",
       "--calibrate-frame",
       "--control-token-file",
       "--natnet",
       "--natnet-version",
       "--natnet-wait",
       "--natnet-garbage",
       "--natnet-seed"},
      {"--register"}, {"--as-fast-as-possible", "--loop", "--upload", "--bind", "--quiet"});
  if (!options.has("--take")) throw UsageError("--take is required");
  const bool is_natnet = options.has("--natnet");
  if (static_cast<int>(options.has("--udp")) + static_cast<int>(options.has("--tcp")) +
          static_cast<int>(is_natnet) !=
      1)
    throw UsageError("give exactly one of --udp HOST:PORT, --tcp HOST:PORT and --natnet HOST:PORT");
  const PlaybackChoices playback = playback_choices(options, 1);
  const double speed = playback.speed;
  const bool is_paced = playback.is_paced;
  const std::uint64_t loops = playback.loops;
  const bool is_quiet = playback.is_quiet;
  const std::uint32_t source_id = playback.source_id;
  const bool wants_bind = options.has("--bind");
  const std::vector<std::string> registers = options.values.count("--register")
                                                 ? options.values.at("--register")
                                                 : std::vector<std::string>{};
  if (wants_bind && registers.empty()) throw UsageError("--bind needs at least one --register");
  if (options.has("--upload") && registers.empty()) throw UsageError("--upload needs --register");

  const fs::path take_path = options.value("--take");
  std::string origin;
  const auto load_start = Clock::now();
  const Take take = load_take(options, take_path, origin);
  const double load_s = std::chrono::duration<double>(Clock::now() - load_start).count();
  if (take.marker_count() == 0 || take.frame_count() == 0) {
    throw InvalidInputError("'" + take_path.string() + "' holds no marker frames");
  }
  const facerelay::replay::FrameRange range = frame_range(options, take.frame_count());
  const std::size_t first = range.first;
  const std::size_t end = range.end;
  std::optional<std::size_t> calibrate_frame;
  if (options.has("--calibrate-frame")) {
    calibrate_frame = parse_count("--calibrate-frame", options.value("--calibrate-frame"));
    if (*calibrate_frame >= take.frame_count()) {
      throw UsageError("--calibrate-frame " + std::to_string(*calibrate_frame) + " of a take of " +
                       std::to_string(take.frame_count()) + " frames");
    }
  }
  const std::string source_name =
      options.has("--source-name") ? options.value("--source-name") : take_path.filename().string();
  const v1::StreamDescription description =
      client::stream_description(take, source_id, source_name);

  const bool is_udp = options.has("--udp");
  const std::string transport = is_natnet ? "--natnet" : is_udp ? "--udp" : "--tcp";
  const auto [host, port] = host_port(transport, options.value(transport));
  if (!is_quiet) {
    std::printf(
        "facerelay-replay: %s (%s): frames %zu..%zu of %zu at %g Hz, %zu markers, %s%s\n",
        take_path.string().c_str(), origin.c_str(), first, end - 1, take.frame_count(),
        take.rate_hz, take.marker_count(), units_name(take.units),
        load_s > 0.5 ? (", loaded in " + std::to_string(load_s).substr(0, 4) + " s").c_str() : "");
  }

  // The NatNet server first, so that the daemon's client is answered while rigs register.
  std::unique_ptr<replay::NatnetTakeServer> natnet;
  if (is_natnet) {
    replay::NatnetTakeServerOptions n;
    n.host = host;
    n.port = port;
    if (options.has("--natnet-version"))
      n.version = natnet_version(options.value("--natnet-version"));
    natnet = std::make_unique<replay::NatnetTakeServer>(take, n);
    std::printf("facerelay-replay: natnet server on %s:%u (NatNet %u.%u), waiting for a client\n",
                host.c_str(), natnet->port(), n.version.major, n.version.minor);
    std::fflush(stdout);
  }

  // Control first: rigs, binding; the calibration waits for the stream's description.
  std::string control_token;
  if (options.has("--control-token-file"))
    control_token = client::read_control_token(options.value("--control-token-file"));
  std::unique_ptr<client::Client> control;
  const bool needs_control = !registers.empty() || calibrate_frame.has_value();
  if (needs_control) {
    client::ConnectOptions c;
    if (options.has("--control")) {
      std::tie(c.host, c.port) = host_port("--control", options.value("--control"));
    } else if (is_udp || is_natnet) {
      throw UsageError("with " + transport +
                       ", --register and --calibrate-frame need --control HOST:PORT");
    } else {
      c.host = host;
      c.port = port;
    }
    c.client_name = "facerelay-replay";
    c.control_token = control_token;
    control = std::make_unique<client::Client>(c);
  }
  std::vector<std::uint32_t> rig_ids;
  for (const std::string& entry : registers) {
    const std::size_t eq = entry.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == entry.size())
      throw UsageError("--register needs NAME=RIG, got '" + entry + "'");
    const std::string name = entry.substr(0, eq);
    const fs::path rig = entry.substr(eq + 1);
    try {
      const v1::RegisterRigResult r = options.has("--upload")
                                          ? control->upload_rig(name, rig)
                                          : control->register_rig(name, fs::absolute(rig));
      rig_ids.push_back(r.rig_id());
      if (!is_quiet)
        std::printf("facerelay-replay: registered rig %u '%s' (%u vertices)\n", r.rig_id(),
                    name.c_str(), r.vertex_count());
    } catch (const client::RequestError& e) {
      if (e.status() != v1::STATUS_CODE_ALREADY_EXISTS) throw;
      const std::optional<v1::RigInfo> existing = control->find_rig(name);
      if (!existing) throw;
      rig_ids.push_back(existing->rig_id());
      if (!is_quiet)
        std::printf("facerelay-replay: rig %u '%s' was registered already\n", existing->rig_id(),
                    name.c_str());
    }
  }
  if (wants_bind) control->bind_source(source_id, rig_ids);
  if (natnet) {
    NatnetRun r{take, *natnet, control.get(), description, source_id, first,
                end,  loops,   speed,         is_paced,    is_quiet,  calibrate_frame};
    if (options.has("--natnet-wait"))
      r.wait_s = parse_seconds("--natnet-wait", options.value("--natnet-wait"));
    if (options.has("--natnet-garbage"))
      r.garbage = parse_count("--natnet-garbage", options.value("--natnet-garbage"));
    if (options.has("--natnet-seed"))
      r.seed =
          static_cast<std::uint32_t>(parse_count("--natnet-seed", options.value("--natnet-seed")));
    return stream_natnet(r);
  }

  std::unique_ptr<client::MarkerSource> source;
  if (is_udp) {
    client::UdpSourceOptions u;
    u.host = host;
    u.port = port;
    if (options.has("--description-interval")) {
      const double s =
          parse_number("--description-interval", options.value("--description-interval"));
      if (!(s > 0.0)) throw UsageError("option --description-interval needs a positive time");
      u.description_interval = std::chrono::nanoseconds(static_cast<std::int64_t>(s * 1e9));
    }
    source = std::make_unique<client::UdpSource>(u, description);
  } else {
    client::ConnectOptions c;
    c.host = host;
    c.port = port;
    c.client_name = "facerelay-replay source " + std::to_string(source_id);
    c.control_token = control_token;
    source = std::make_unique<client::TcpSource>(c, description);
  }

  v1::MarkerFrame frame;
  if (calibrate_frame) {
    await_description(*control, *source, description);
    client::marker_frame(take, *calibrate_frame, description, 0, client::realtime_ns(), frame);
    const v1::CalibrateActorResult r = control->calibrate(source_id, frame);
    if (!is_quiet)
      std::printf("facerelay-replay: calibrated source %u on frame %zu (%u valid markers)\n",
                  source_id, *calibrate_frame, r.valid_marker_count());
  }

  struct sigaction action {};
  action.sa_handler = on_signal;
  sigemptyset(&action.sa_mask);
  ::sigaction(SIGINT, &action, nullptr);
  ::sigaction(SIGTERM, &action, nullptr);

  const double t_first = take.timestamps_s[first];
  const double period = take.timestamps_s[end - 1] - t_first + 1.0 / take.rate_hz;
  if (!is_quiet) {
    std::printf(
        "facerelay-replay: streaming source %u '%s' over %s %s:%u, %s%s\n", source_id,
        source_name.c_str(), is_udp ? "udp" : "tcp", host.c_str(), port,
        is_paced ? ("speed x" + std::to_string(speed).substr(0, 4)).c_str() : "as fast as possible",
        loops == 0  ? ", looping until SIGINT"
        : loops > 1 ? (", " + std::to_string(loops) + " loops").c_str()
                    : "");
  }
  std::uint64_t sequence = 0;
  std::uint64_t loops_done = 0;
  double max_late_s = 0.0;
  double sum_late_s = 0.0;
  const Clock::time_point start = Clock::now();
  while (!g_stop && (loops == 0 || loops_done < loops)) {
    for (std::size_t f = first; f < end && !g_stop; ++f) {
      if (is_paced) {
        const double due_s =
            (static_cast<double>(loops_done) * period + take.timestamps_s[f] - t_first) / speed;
        const Clock::time_point due = start + std::chrono::duration_cast<Clock::duration>(
                                                  std::chrono::duration<double>(due_s));
        sleep_until(due);
        if (g_stop) break;
        const double late = std::chrono::duration<double>(Clock::now() - due).count();
        max_late_s = std::max(max_late_s, late);
        sum_late_s += late;
      }
      client::marker_frame(take, f, description, ++sequence, client::realtime_ns(), frame);
      source->send(frame);
    }
    if (!g_stop) ++loops_done;
  }
  const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
  const client::SourceCounters& c = source->counters();
  const double rate =
      elapsed_s > 0.0 && c.frames > 1 ? static_cast<double>(c.frames) / elapsed_s : 0.0;
  std::printf(
      "facerelay-replay: sent %llu frames (%llu loop%s%s) in %.3f s: %.1f frames/s (take %g Hz x "
      "%g)",
      static_cast<unsigned long long>(c.frames), static_cast<unsigned long long>(loops_done),
      loops_done == 1 ? "" : "s", g_stop ? ", interrupted" : "", elapsed_s, rate, take.rate_hz,
      is_paced ? speed : 0.0);
  if (is_paced && c.frames > 0) {
    std::printf(", lateness mean %.3f ms max %.3f ms",
                1e3 * sum_late_s / static_cast<double>(c.frames), 1e3 * max_late_s);
  }
  std::printf(", %s %s:%u, %llu descriptions", is_udp ? "udp" : "tcp", host.c_str(), port,
              static_cast<unsigned long long>(c.descriptions));
  if (is_udp) {
    std::printf(", %llu datagrams, %llu fragmented frames",
                static_cast<unsigned long long>(c.datagrams),
                static_cast<unsigned long long>(c.fragmented_frames));
  }
  std::printf("\n");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  static const std::string usage = std::string(kUsage) + facerelay::replay::kLiveLinkFaceUsage;
  return facerelay::cli::tool_main("facerelay-replay", usage.c_str(), argc, argv, run);
}
