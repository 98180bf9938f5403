#include "clients/replay/live_link_face_replay.h"

#include <time.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <stdexcept>
#include <thread>
#include <tuple>
#include <vector>

#include "clients/common/command_line.h"
#include "clients/lib/client.h"
#include "clients/lib/envelope_stream.h"
#include "clients/lib/errors.h"
#include "clients/lib/live_link_face_sender.h"
#include "clients/replay/playback_choices.h"
#include "core/errors.h"
#include "core/live_link_csv.h"

namespace facerelay::replay {

namespace {

using Clock = std::chrono::steady_clock;
using cli::parse_count;
using cli::parse_number;
using cli::UsageError;

/// Sleeps until `deadline` on the monotonic clock; returns early when `stop` is set.
void sleep_until(Clock::time_point deadline, const volatile std::sig_atomic_t& stop) {
  const auto ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(deadline.time_since_epoch()).count();
  timespec t{};
  t.tv_sec = static_cast<time_t>(ns / 1'000'000'000);
  t.tv_nsec = static_cast<long>(ns % 1'000'000'000);
  while (!stop) {
    const int rc = ::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, nullptr);
    if (rc != EINTR) return;
  }
}

/// Registers rig NAME=RIG (a path on the daemon's host, or uploaded with --upload); an
/// already registered NAME is reused. Returns its id.
std::uint32_t register_rig(client::Client& control, const std::string& entry,
                           const cli::Options& options) {
  const std::size_t eq = entry.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == entry.size())
    throw UsageError("--register needs NAME=RIG, got '" + entry + "'");
  const std::string name = entry.substr(0, eq);
  const std::filesystem::path rig = entry.substr(eq + 1);
  try {
    const v1::RegisterRigResult r =
        options.has("--upload") ? control.upload_rig(name, rig)
                                : control.register_rig(name, std::filesystem::absolute(rig));
    if (!options.has("--quiet"))
      std::printf("facerelay-replay: registered rig %u '%s'\n", r.rig_id(), name.c_str());
    return r.rig_id();
  } catch (const client::RequestError& e) {
    if (e.status() != v1::STATUS_CODE_ALREADY_EXISTS) throw;
    const std::optional<v1::RigInfo> existing = control.find_rig(name);
    if (!existing) throw;
    return existing->rig_id();
  }
}

/// Sends `packet` until the daemon has taken a frame of `source_id` (again every 100 ms:
/// UDP may lose it), bounded by 3 s.
void await_frame(client::Client& control, client::LiveLinkFaceSender& sender,
                 const wire::LiveLinkFacePacket& packet, std::uint32_t source_id) {
  const auto received = [&] {
    const v1::GetStatsResult stats = control.stats();
    for (const v1::SourceStats& s : stats.sources())
      if (s.source_id() == source_id) return s.frames_received();
    return std::uint64_t{0};
  };
  const std::uint64_t before = received();
  const Clock::time_point deadline = Clock::now() + std::chrono::seconds(3);
  for (;;) {
    sender.send(packet);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (received() > before) return;
    if (Clock::now() > deadline) {
      throw client::TimeoutError("the daemon took no frame of source " + std::to_string(source_id) +
                                 " within 3 s (is --live-link-face its Live Link Face port, and "
                                 "--source-id this device's source?)");
    }
  }
}

}  // namespace

const char* const kLiveLinkFaceUsage = R"(
  facerelay-replay [--take FILE.csv] --live-link-face HOST:PORT [options]

Live Link Face: the CSV take sent as the iPhone app streams it, one UDP datagram per row
(header-only at a lost-tracking row), to the daemon's --live-link-face-port; the daemon
makes the markers itself (its --face-kit-directory). Without --take only the control
steps run (for a phone that streams already). Options (defaults in brackets):
  --live-link-face HOST:PORT  the daemon's Live Link Face port
  --device-id S               the datagrams' device id [7A1B2C3D-0000-4000-8000-0123456789AB]
  --subject-name S            the subject name, the source's name [the take's file stem]
  --speed X / --as-fast-as-possible / --loop / --loops N / --first-frame N /
  --frame-count N / --quiet   as above
control, on a TCP connection before streaming:
  --control HOST:PORT         the daemon's TCP port
  --register NAME=RIG / --upload / --control-token-file F   as above
  --source-id N               the daemon's source of the device [1000, its first]
  --bind                      drive the registered rigs from source N
  --bind-curves               the same, by the curves (RIG_DRIVE_CURVES: the rigs' example
                              shapes weighted by the curves, no markers, no calibration)
  --calibrate-frame N         send row N first, then calibrate the actor on it
  --calibrate-current         calibrate the actor on source N's newest frame (a phone's)
)";

bool wants_live_link_face(const std::vector<std::string>& args) {
  return std::find(args.begin(), args.end(), "--live-link-face") != args.end();
}

int run_live_link_face(const std::vector<std::string>& args,
                       const volatile std::sig_atomic_t& stop) {
  const cli::Options options =
      cli::parse_options(args,
                         {"--take", "--live-link-face", "--device-id", "--subject-name", "--speed",
                          "--loops", "--first-frame", "--frame-count", "--control", "--source-id",
                          "--calibrate-frame", "--control-token-file"},
                         {"--register"},
                         {"--as-fast-as-possible", "--loop", "--quiet", "--upload", "--bind",
                          "--bind-curves", "--calibrate-current"});
  std::pair<std::string, std::uint16_t> target;
  try {
    target = client::parse_host_port(options.value("--live-link-face"));
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("option --live-link-face: ") + e.what());
  }
  const PlaybackChoices playback = playback_choices(options, 1000);
  const double speed = playback.speed;
  const bool is_paced = playback.is_paced;
  const std::uint64_t loops = playback.loops;
  const bool is_quiet = playback.is_quiet;
  const std::uint32_t source_id = playback.source_id;
  const std::vector<std::string> registers = options.all("--register");
  const bool is_bound = options.has("--bind") || options.has("--bind-curves");
  if (options.has("--bind") && options.has("--bind-curves"))
    throw UsageError("--bind and --bind-curves exclude each other");
  if (is_bound && registers.empty())
    throw UsageError("--bind and --bind-curves need at least one --register");
  if (options.has("--calibrate-frame") && options.has("--calibrate-current"))
    throw UsageError("--calibrate-frame and --calibrate-current exclude each other");
  if (options.has("--calibrate-frame") && !options.has("--take"))
    throw UsageError("--calibrate-frame needs --take");

  std::unique_ptr<client::Client> control;
  if (!registers.empty() || options.has("--calibrate-frame") ||
      options.has("--calibrate-current")) {
    if (!options.has("--control"))
      throw UsageError("--register, --calibrate-frame and --calibrate-current need --control");
    client::ConnectOptions c;
    try {
      std::tie(c.host, c.port) = client::parse_host_port(options.value("--control"));
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("option --control: ") + e.what());
    }
    c.client_name = "facerelay-replay live link face";
    if (options.has("--control-token-file"))
      c.control_token = client::read_control_token(options.value("--control-token-file"));
    control = std::make_unique<client::Client>(c);
  }
  std::vector<std::uint32_t> rig_ids;
  for (const std::string& entry : registers)
    rig_ids.push_back(register_rig(*control, entry, options));
  if (is_bound) {
    const bool by_curves = options.has("--bind-curves");
    control->bind_source(source_id, rig_ids,
                         by_curves ? v1::RIG_DRIVE_CURVES : v1::RIG_DRIVE_MARKERS);
    if (!is_quiet)
      std::printf("facerelay-replay: source %u drives %zu rig(s) by its %s\n", source_id,
                  rig_ids.size(), by_curves ? "curves" : "markers");
  }
  if (options.has("--calibrate-current")) {
    const v1::CalibrateActorResult r = control->calibrate(source_id);
    std::printf("facerelay-replay: calibrated source %u on its frame %llu (%u valid markers)\n",
                source_id, static_cast<unsigned long long>(r.source_sequence()),
                r.valid_marker_count());
  }
  if (!options.has("--take")) {
    if (!control) throw UsageError("give --take, or control steps to run");
    return 0;
  }

  const std::filesystem::path take_path = options.value("--take");
  if (take_path.extension() != ".csv" && take_path.extension() != ".CSV") {
    throw UsageError("--live-link-face plays a Live Link Face CSV take, not '" +
                     take_path.string() + "'");
  }
  const Take take = read_live_link_csv(take_path);
  const FrameRange range = frame_range(options, take.frame_count());
  const std::size_t first = range.first;
  const std::size_t end = range.end;
  const std::string device_id = options.has("--device-id") ? options.value("--device-id")
                                                           : "7A1B2C3D-0000-4000-8000-0123456789AB";
  const std::string subject =
      options.has("--subject-name") ? options.value("--subject-name") : take_path.stem().string();
  // Every datagram is made before the first is sent: sending costs no parsing.
  std::vector<wire::LiveLinkFacePacket> packets;
  packets.reserve(end - first);
  for (std::size_t f = first; f < end; ++f)
    packets.push_back(client::live_link_face_packet(take, f, device_id, subject));

  client::LiveLinkFaceSender sender(target.first, target.second);
  if (options.has("--calibrate-frame")) {
    const std::size_t row = parse_count("--calibrate-frame", options.value("--calibrate-frame"));
    if (row >= take.frame_count() || take.frame_valid[row] == 0)
      throw UsageError("--calibrate-frame " + std::to_string(row) + " is no tracked row");
    await_frame(*control, sender, client::live_link_face_packet(take, row, device_id, subject),
                source_id);
    const v1::CalibrateActorResult r = control->calibrate(source_id);
    if (!is_quiet)
      std::printf("facerelay-replay: calibrated source %u on row %zu (%u valid markers)\n",
                  source_id, row, r.valid_marker_count());
  }
  if (!is_quiet) {
    std::printf(
        "facerelay-replay: %s (Live Link Face CSV, %zu curves): rows %zu..%zu of %zu at %g Hz "
        "as device %s subject '%s' to udp %s:%u, %s\n",
        take_path.string().c_str(), take.channel_count(), first, end - 1, take.frame_count(),
        take.rate_hz, device_id.c_str(), subject.c_str(), target.first.c_str(), target.second,
        is_paced ? ("speed x" + std::to_string(speed).substr(0, 4)).c_str()
                 : "as fast as possible");
  }

  const double t_first = take.timestamps_s[first];
  const double period = take.timestamps_s[end - 1] - t_first + 1.0 / take.rate_hz;
  std::uint64_t loops_done = 0;
  std::uint64_t sent = 0;
  std::uint64_t header_only = 0;
  double max_late_s = 0.0;
  double sum_late_s = 0.0;
  const std::uint64_t bytes_before = sender.bytes();
  const Clock::time_point start = Clock::now();
  while (!stop && (loops == 0 || loops_done < loops)) {
    for (std::size_t i = 0; i < packets.size() && !stop; ++i) {
      if (is_paced) {
        const double due_s =
            (static_cast<double>(loops_done) * period + take.timestamps_s[first + i] - t_first) /
            speed;
        const Clock::time_point due = start + std::chrono::duration_cast<Clock::duration>(
                                                  std::chrono::duration<double>(due_s));
        sleep_until(due, stop);
        if (stop) break;
        const double late = std::chrono::duration<double>(Clock::now() - due).count();
        max_late_s = std::max(max_late_s, late);
        sum_late_s += late;
      }
      sender.send(packets[i]);
      ++sent;
      header_only += packets[i].has_curves ? 0 : 1;
    }
    if (!stop) ++loops_done;
  }
  const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
  std::printf(
      "facerelay-replay: sent %llu Live Link Face datagrams (%llu header-only, %llu loop%s%s) in "
      "%.3f s: %.1f datagrams/s (take %g Hz x %g)",
      static_cast<unsigned long long>(sent), static_cast<unsigned long long>(header_only),
      static_cast<unsigned long long>(loops_done), loops_done == 1 ? "" : "s",
      stop ? ", interrupted" : "", elapsed_s,
      elapsed_s > 0.0 ? static_cast<double>(sent) / elapsed_s : 0.0, take.rate_hz,
      is_paced ? speed : 0.0);
  if (is_paced && sent > 0) {
    std::printf(", lateness mean %.3f ms max %.3f ms", 1e3 * sum_late_s / static_cast<double>(sent),
                1e3 * max_late_s);
  }
  std::printf(", %llu bytes to udp %s:%u\n",
              static_cast<unsigned long long>(sender.bytes() - bytes_before), target.first.c_str(),
              target.second);
  return 0;
}

}  // namespace facerelay::replay
