// Replay-driven integration tests with real processes on loopback: facerelayd on
// ephemeral ports, rigs built by facerelay-rig, a take made by facerelay-kit from a slice
// of a bundled Live Link Face recording, streamed by facerelay-replay over UDP and TCP
// into the daemon, received by facerelay-sub processes and compared frame by frame with
// `facerelay-rig apply` of the same take calibrated on the same frame.
//
// Every child is killed in teardown; every wait is bounded; nothing asserts on time.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "clients/lib/client.h"
#include "clients/lib/marker_source.h"
#include "clients/lib/take_frames.h"
#include "core/c3d.h"
#include "core/live_link_csv.h"
#include "core/remapper.h"
#include "core/rig.h"
#include "core/rig_file.h"
#include "core/take.h"
#include "core/vertex_cache.h"
#include "proto/wire/framing.h"
#include "proto/wire/marker_packing.h"
#include "test_data.h"
#include "tests/integration/child_process.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using test::Child;
using test::daemon_command;
using test::eventually;
using test::run_tool;
using test::slurp;

// The slice of alex_rom_3 (30 Hz, no lost frames) the take is made of, resampled by the
// kit at 120 Hz: about 1.5 s.
constexpr std::size_t kSliceFirst = 600;
constexpr std::size_t kSliceFrames = 46;
constexpr double kTakeRate = 120.0;
constexpr std::size_t kNeutralFrame = 0;

std::uint64_t vm_rss_kib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoull(line.substr(6));
  }
  return 0;
}

const v1::SourceStats* source_stats(const v1::GetStatsResult& stats, std::uint32_t id) {
  for (const v1::SourceStats& s : stats.sources()) {
    if (s.source_id() == id) return &s;
  }
  return nullptr;
}

const v1::SubscriberStats* subscriber_stats(const v1::GetStatsResult& stats,
                                            const std::string& name) {
  for (const v1::SubscriberStats& s : stats.subscribers()) {
    if (s.client_name() == name) return &s;
  }
  return nullptr;
}

struct RigData {
  std::string name;
  fs::path rig_file;
  std::vector<std::vector<float>> reference;  // the offline remap of every frame (3 V)
  std::vector<float> rest;                    // the rig's rest pose (3 V)
};

class ReplayTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = test::scratch_dir("facerelay_replay_test");
    const fs::path kit = test::ict_kit();
    const fs::path layout = kit / "markers/ict39.json";
    // The two rigs, built at once (two cores).
    rigs_ = {{"target_a", dir_ / "target_a.rig", {}, {}},
             {"target_b", dir_ / "target_b.rig", {}, {}}};
    {
      std::vector<std::unique_ptr<Child>> builds;
      for (const RigData& rig : rigs_) {
        builds.push_back(std::make_unique<Child>(
            std::vector<std::string>{FACERELAY_RIG_EXE, "build", "--mesh",
                                     (kit / "identities" / (rig.name + ".obj")).string(),
                                     "--layout", layout.string(), "--out", rig.rig_file.string()},
            dir_ / ("build_" + rig.name + ".out"), dir_ / ("build_" + rig.name + ".err")));
      }
      for (auto& b : builds) {
        const std::optional<int> status = b->wait_for(60s);
        if (!status || *status != 0) {
          setup_error_ = "facerelay-rig build failed: " + b->describe();
          return;
        }
      }
    }
    // The take: a slice of alex_rom_3 made into the actor's markers by the kit.
    Take live_link = read_live_link_csv(test::data_path("takes/arkit/alex_rom_3.csv"));
    Take slice;
    slice.rate_hz = live_link.rate_hz;
    slice.channel_names = live_link.channel_names;
    const std::size_t C = live_link.channel_count();
    for (std::size_t f = kSliceFirst; f < kSliceFirst + kSliceFrames; ++f) {
      slice.timestamps_s.push_back(live_link.timestamps_s[f] - live_link.timestamps_s[kSliceFirst]);
      slice.timecodes.push_back(live_link.timecodes[f]);
      slice.frame_valid.push_back(live_link.frame_valid[f]);
      slice.channels.insert(slice.channels.end(), live_link.channels.begin() + f * C,
                            live_link.channels.begin() + (f + 1) * C);
    }
    slice_csv_ = dir_ / "slice.csv";
    write_live_link_csv(slice_csv_, slice);
    take_ = dir_ / "take.c3d";
    if (run_tool({FACERELAY_KIT_EXE, "synth", "--kit", kit.string(), "--layout", layout.string(),
                  "--actor", (kit / "identities/actor.obj").string(), "--take", slice_csv_.string(),
                  "--rate", std::to_string(kTakeRate), "--out", take_.string()},
                 dir_, "synth") != 0) {
      setup_error_ = "facerelay-kit synth failed";
      return;
    }
    // The offline reference of each rig: core's Remapper on the take, calibrated on the
    // same frame, as `facerelay-rig apply` runs it (double markers in the take's unit,
    // lost frames holding the previous output).
    const Take take = read_c3d(take_);
    for (RigData& rig : rigs_) {
      auto compiled = std::make_shared<const Rig>(read_rig(rig.rig_file));
      rig.rest = compiled->rest;
      const std::size_t K = compiled->marker_count();
      std::vector<int> column(K);
      for (std::size_t k = 0; k < K; ++k) {
        column[k] = take.marker_index(compiled->marker_names[k]);
        if (column[k] < 0) {
          setup_error_ = "the take lacks marker " + compiled->marker_names[k];
          return;
        }
      }
      std::vector<Eigen::Vector3d> markers(K);
      std::vector<std::uint8_t> validity(K);
      const auto load_frame = [&](std::size_t f) {
        std::size_t valid = 0;
        for (std::size_t k = 0; k < K; ++k) {
          const auto m = static_cast<std::size_t>(column[k]);
          validity[k] = take.is_valid(f, m) ? 1 : 0;
          markers[k] = validity[k]
                           ? take.position(f, m)
                           : Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
          valid += validity[k];
        }
        return valid;
      };
      Remapper remapper(compiled);
      load_frame(kNeutralFrame);
      remapper.calibrate(markers, validity);
      std::vector<float> out(compiled->rest);
      for (std::size_t f = 0; f < take.frame_count(); ++f) {
        if (take.frame_valid[f] != 0 && load_frame(f) > 0) remapper.apply(markers, validity, out);
        rig.reference.push_back(out);
      }
    }
    frame_count_ = take.frame_count();
  }

  void SetUp() override {
    ASSERT_TRUE(setup_error_.empty()) << setup_error_;
    ASSERT_GT(frame_count_, 100u);
    start_daemon();
  }

  void TearDown() override {
    stop_daemon();
    children_.clear();  // kills whatever still runs
  }

  // SIGINT, as an operator's Ctrl-C: the daemon must stop cleanly.
  void stop_daemon() {
    control_.reset();
    stop_daemon_cleanly(daemon_);
  }

  // facerelayd on ephemeral ports, learnt from its "listening" line; with a state
  // directory when `state` is not empty.
  void start_daemon(const fs::path& state = {}) {
    static int run = 0;
    const std::string name = "daemon_" + std::to_string(++run);
    std::vector<std::string> argv =
        daemon_command(FACERELAYD_EXE, dir_, "warning", {"--marker-filter", "none"});
    if (!state.empty()) argv.insert(argv.end(), {"--state-directory", state.string()});
    daemon_ = std::make_unique<Child>(argv, dir_ / (name + ".out"), dir_ / (name + ".err"));
    const std::regex listening(R"(facerelayd listening udp=(\d+) tcp=(\d+) metrics=(\d+))");
    const auto m = daemon_->await_output(listening, 10s);
    ASSERT_TRUE(m) << "facerelayd printed no listening line\n" << daemon_->describe();
    udp_port_ = static_cast<std::uint16_t>(std::stoi((*m)[1]));
    tcp_port_ = static_cast<std::uint16_t>(std::stoi((*m)[2]));
    ASSERT_TRUE(eventually(
        [&] {
          try {
            control_ = std::make_unique<client::Client>(connect_options("test-control"));
            return true;
          } catch (const client::ClientError&) {
            return false;
          }
        },
        10s))
        << "facerelayd does not accept connections\n"
        << daemon_->describe();
  }

  client::ConnectOptions connect_options(const std::string& name, int receive_buffer = 0) const {
    client::ConnectOptions o;
    o.host = "127.0.0.1";
    o.port = tcp_port_;
    o.client_name = name;
    o.timeout = 10s;
    o.receive_buffer_bytes = receive_buffer;
    return o;
  }

  std::string tcp_address() const { return "127.0.0.1:" + std::to_string(tcp_port_); }
  std::string udp_address() const { return "127.0.0.1:" + std::to_string(udp_port_); }

  Child& spawn(const std::vector<std::string>& argv, const std::string& name) {
    return spawn_child(children_, dir_, argv, name);
  }

  void register_rigs() {
    for (const RigData& rig : rigs_) control_->register_rig(rig.name, rig.rig_file);
  }

  /// A facerelay-sub of one rig that stops after the take's frames; returns it once it
  /// has subscribed.
  Child& start_sub(const RigData& rig, const std::string& encoding, const std::string& name) {
    Child& sub = spawn({FACERELAY_SUB_EXE, "--connect", tcp_address(), "--rig", rig.name,
                        "--encoding", encoding, "--frames", std::to_string(frame_count_),
                        "--idle-timeout", "15", "--frvc", (dir_ / (name + ".frvc")).string(),
                        "--json", (dir_ / (name + ".json")).string(), "--name", name, "--quiet"},
                       name);
    EXPECT_TRUE(sub.await_output(std::regex("subscribed to"), 10s)) << sub.describe();
    return sub;
  }

  /// facerelay-replay of the take over `transport` ("--udp" or "--tcp"), registering
  /// (the rigs exist already: reused), binding and calibrating on the neutral frame.
  std::vector<std::string> replay_args(const std::string& transport, std::uint32_t source_id,
                                       const std::vector<std::string>& extra = {}) const {
    std::vector<std::string> argv = {FACERELAY_REPLAY_EXE,
                                     "--take",
                                     take_.string(),
                                     transport,
                                     transport == "--udp" ? udp_address() : tcp_address(),
                                     "--control",
                                     tcp_address(),
                                     "--source-id",
                                     std::to_string(source_id),
                                     "--calibrate-frame",
                                     std::to_string(kNeutralFrame),
                                     "--bind"};
    for (const RigData& rig : rigs_) {
      argv.push_back("--register");
      argv.push_back(rig.name + "=" + rig.rig_file.string());
    }
    argv.insert(argv.end(), extra.begin(), extra.end());
    return argv;
  }

  /// Checks a finished subscriber: every frame, no gap, and its FRVC against the rig's
  /// reference (bit for bit for float32; within scale / 2 per coordinate for int16,
  /// scale = max |reference − rest| / 32767 as the daemon's encoder picks it).
  void check_sub(Child& sub, const RigData& rig, const std::string& name, bool is_int16) {
    const std::optional<int> status = sub.wait_for(30s);
    ASSERT_EQ(status, std::optional<int>(0)) << sub.describe();
    const nlohmann::json j = nlohmann::json::parse(slurp(dir_ / (name + ".json")));
    ASSERT_EQ(j.at("rigs").size(), 1u);
    const nlohmann::json& r = j.at("rigs")[0];
    EXPECT_EQ(r.at("name"), rig.name);
    EXPECT_EQ(r.at("frames").get<std::size_t>(), frame_count_) << name;
    EXPECT_EQ(r.at("gaps").get<std::size_t>(), 0u) << name;
    EXPECT_EQ(r.at("missing").get<std::size_t>(), 0u) << name;
    EXPECT_EQ(r.at("out_of_order").get<std::size_t>(), 0u) << name;
    EXPECT_EQ(j.at("server_dropped").get<std::size_t>(), 0u) << name;
    std::cout << name << ": " << r.at("frames") << " frames, " << r.at("fps")
              << " frames/s, latency p50 " << r.at("p50_us") << " us p99 " << r.at("p99_us")
              << " us p99.9 " << r.at("p999_us") << " us\n";
    // The latency split at the daemon's publish time: both parts positive on one clock, and
    // as each frame's parts are at most its whole, each part's quantile is at most the whole's.
    for (const char* part : {"capture_to_publish", "publish_to_decoded"}) {
      for (const char* q : {"p50_us", "p99_us", "p999_us"}) {
        const double value = r.at(part).at(q).get<double>();
        EXPECT_GT(value, 0.0) << name << " " << part << " " << q;
        EXPECT_LE(value, r.at(q).get<double>()) << name << " " << part << " " << q;
      }
    }
    std::cout << name << ": capture to publish p50 " << r.at("capture_to_publish").at("p50_us")
              << " us, publish to decoded p50 " << r.at("publish_to_decoded").at("p50_us")
              << " us\n";

    const fs::path received = dir_ / (name + ".frvc");
    const VertexCacheHeader got = read_vertex_cache_header(received);
    ASSERT_EQ(got.frame_count, rig.reference.size());
    ASSERT_EQ(got.vertex_count, rig.rest.size() / 3);
    std::size_t differing_frames = 0;
    double worst_excess = -std::numeric_limits<double>::infinity();
    for (std::uint32_t k = 0; k < got.frame_count; ++k) {
      const Vertices a = read_vertex_cache_frame(received, k);
      const std::vector<float>& b = rig.reference[k];
      if (!is_int16) {
        bool is_same = true;
        for (std::size_t i = 0; i < b.size(); ++i) {
          const float x = static_cast<float>(a.data()[i]);
          if (std::memcmp(&x, &b[i], sizeof x) != 0) is_same = false;
        }
        if (!is_same) ++differing_frames;
        continue;
      }
      float max_delta = 0.0f;
      for (std::size_t i = 0; i < b.size(); ++i)
        max_delta = std::max(max_delta, std::abs(b[i] - rig.rest[i]));
      const double scale = static_cast<double>(max_delta / 32767.0f);
      bool is_within = true;
      for (std::size_t i = 0; i < b.size(); ++i) {
        // Float rounding of rest + scale q comes on top of scale / 2 (vertex_encoding.h).
        const double bound = scale / 2 * (1 + 1e-5) + 2.4e-7 * std::abs(b[i]);
        const double error = std::abs(a.data()[i] - static_cast<double>(b[i]));
        worst_excess = std::max(worst_excess, error - bound);
        if (error > bound) is_within = false;
      }
      if (!is_within) ++differing_frames;
    }
    EXPECT_EQ(differing_frames, 0u)
        << name
        << (is_int16
                ? ": frames beyond scale / 2 (worst excess " + std::to_string(worst_excess) + ")"
                : ": frames not bit-exact");
  }

  /// Replays over `transport` to two subscribers per rig (float32 and int16) and checks
  /// every received frame.
  void replay_to_two_subscribers_per_rig(const std::string& transport, std::uint32_t source_id) {
    register_rigs();
    const std::string tag = transport.substr(2);
    std::vector<std::pair<Child*, std::string>> subs;
    for (const RigData& rig : rigs_) {
      for (const std::string encoding : {"float32", "int16"}) {
        const std::string name = tag + "_" + rig.name + "_" + encoding;
        subs.emplace_back(&start_sub(rig, encoding, name), name);
      }
    }
    // Half speed, deeper queues: four subscribers write 320 kB per frame each on a shared machine.
    Child& replay = spawn(replay_args(transport, source_id, {"--speed", "0.5"}), "replay_" + tag);
    const std::optional<int> status = replay.wait_for(30s);
    ASSERT_EQ(status, std::optional<int>(0)) << replay.describe();
    std::cout << replay.out();
    EXPECT_NE(replay.out().find("sent " + std::to_string(frame_count_) + " frames"),
              std::string::npos);
    for (std::size_t i = 0; i < subs.size(); ++i) {
      check_sub(*subs[i].first, rigs_[i / 2], subs[i].second, i % 2 == 1);
    }
    const v1::GetStatsResult stats = control_->stats();
    const v1::SourceStats* source = source_stats(stats, source_id);
    ASSERT_NE(source, nullptr);
    EXPECT_EQ(source->frames_received(), frame_count_);
    EXPECT_EQ(source->frames_in_order(), frame_count_);
    EXPECT_EQ(source->gaps(), 0u);
    for (const v1::RigStats& rig : stats.rigs()) EXPECT_EQ(rig.frames_applied(), frame_count_);
    for (const v1::RigInfo& rig : control_->list_rigs()) {
      EXPECT_TRUE(rig.is_calibrated()) << rig.name();
      EXPECT_EQ(rig.source_id(), source_id) << rig.name();
    }
  }

  static fs::path dir_;
  static std::vector<RigData> rigs_;
  static fs::path slice_csv_;
  static fs::path take_;
  static std::size_t frame_count_;
  static std::string setup_error_;

  std::unique_ptr<Child> daemon_;
  std::vector<std::unique_ptr<Child>> children_;
  std::unique_ptr<client::Client> control_;
  std::uint16_t udp_port_ = 0;
  std::uint16_t tcp_port_ = 0;
};

fs::path ReplayTest::dir_;
std::vector<RigData> ReplayTest::rigs_;
fs::path ReplayTest::slice_csv_;
fs::path ReplayTest::take_;
std::size_t ReplayTest::frame_count_ = 0;
std::string ReplayTest::setup_error_;

TEST_F(ReplayTest, UdpReplayReachesTwoSubscribersPerRigFrameForFrame) {
  replay_to_two_subscribers_per_rig("--udp", 21);
}

TEST_F(ReplayTest, TcpReplayReachesTwoSubscribersPerRigFrameForFrame) {
  replay_to_two_subscribers_per_rig("--tcp", 22);
}

// The drive stream over a whole take: target_a (the paper's weights) and a rig with the
// kit's example correction (its correction and example shapes in the rig file: about
// 20 MB, fetched in pieces), each with one float32 and one drive subscriber. Every drive
// frame, applied by facerelay-sub with the client library's DriveApplier, is the float32
// frame bit for bit; no frame is missing.
TEST_F(ReplayTest, DriveFramesAppliedByTheClientAreTheDaemonsFloat32FramesBitForBit) {
  const fs::path kit = test::ict_kit();
  const fs::path corrected = dir_ / "corrected.rig";
  if (!fs::exists(corrected)) {
    ASSERT_EQ(
        run_tool({FACERELAY_RIG_EXE, "build", "--mesh", (kit / "identities/target_b.obj").string(),
                  "--layout", (kit / "markers/ict39.json").string(), "--out", corrected.string(),
                  "--examples", (kit / "expressions").string(), "--examples-neutral",
                  (kit / "generic_neutral_mesh.obj").string()},
                 dir_, "build_corrected"),
        0);
  }
  const Rig compiled = read_rig(corrected);
  ASSERT_GT(compiled.correction.rank, 0u) << "the rig has no example correction";
  register_rigs();
  control_->register_rig("corrected", corrected);

  std::vector<std::pair<Child*, std::string>> subs;
  for (const std::string rig : {"target_a", "corrected"}) {
    for (const std::string encoding : {"float32", "drive"}) {
      const std::string name = "drive_test_" + rig + "_" + encoding;
      RigData data = rigs_[0];
      data.name = rig;
      subs.emplace_back(&start_sub(data, encoding, name), name);
    }
  }
  std::vector<std::pair<v1::VertexEncoding, std::unique_ptr<client::Client>>> size_probes;
  const std::optional<v1::RigInfo> info = control_->find_rig("corrected");
  ASSERT_TRUE(info);
  for (const v1::VertexEncoding encoding :
       {v1::VERTEX_ENCODING_FLOAT32, v1::VERTEX_ENCODING_DELTA_INT16, v1::VERTEX_ENCODING_DRIVE}) {
    size_probes.emplace_back(encoding, std::make_unique<client::Client>(connect_options(
                                           "sizes " + v1::VertexEncoding_Name(encoding))));
    size_probes.back().second->subscribe(std::array{info->rig_id()}, encoding);
  }
  Child& replay = spawn(
      replay_args("--udp", 25, {"--register", "corrected=" + corrected.string(), "--speed", "0.5"}),
      "replay_drive");
  ASSERT_EQ(replay.wait_for(60s), std::optional<int>(0)) << replay.describe();
  // target_a against the offline reference, both encodings bit for bit.
  check_sub(*subs[0].first, rigs_[0], subs[0].second, false);
  check_sub(*subs[1].first, rigs_[0], subs[1].second, false);
  for (std::size_t i = 2; i < 4; ++i) {
    ASSERT_EQ(subs[i].first->wait_for(30s), std::optional<int>(0)) << subs[i].first->describe();
    const nlohmann::json j = nlohmann::json::parse(slurp(dir_ / (subs[i].second + ".json")));
    const nlohmann::json& r = j.at("rigs")[0];
    EXPECT_EQ(r.at("frames").get<std::size_t>(), frame_count_) << subs[i].second;
    EXPECT_EQ(r.at("gaps").get<std::size_t>(), 0u) << subs[i].second;
    EXPECT_EQ(j.at("server_dropped").get<std::size_t>(), 0u) << subs[i].second;
  }
  // Bytes per frame on the wire, each encoding of the corrected full ICT head: the
  // envelope with its length prefix, the largest seen by a subscriber that reads only
  // now (the daemon's queue kept its newest frames).
  for (auto& [encoding, sizes] : size_probes) {
    client::ReceivedFrame received;
    std::size_t frames = 0;
    std::size_t largest = 0;
    while (sizes->receive_frame(received, 500ms)) {
      v1::Envelope envelope;
      *envelope.mutable_vertex_frame() = received.message;
      const std::size_t size = envelope.ByteSizeLong();
      largest = std::max(largest, size + wire::varint32_size(static_cast<std::uint32_t>(size)));
      ++frames;
    }
    ASSERT_GT(frames, 0u);
    EXPECT_EQ(received.message.encoding(), encoding);
    std::cout << "bytes per frame, " << v1::VertexEncoding_Name(encoding) << ", "
              << compiled.vertex_count << " vertices, " << compiled.marker_count()
              << " markers: " << largest << " (" << frames << " frames)\n";
  }
  std::cout << "rig file of the corrected rig: " << fs::file_size(corrected) << " bytes\n";

  // Every frame of each rig, drive and float32 subscribers' vertex caches byte for byte.
  for (std::size_t i = 0; i < 4; i += 2) {
    const std::string float32 = slurp(dir_ / (subs[i].second + ".frvc"));
    const std::string drive = slurp(dir_ / (subs[i + 1].second + ".frvc"));
    const std::size_t frame_bytes = 12 * std::size_t{compiled.vertex_count};
    ASSERT_EQ(float32.size(), 24 + frame_count_ * frame_bytes) << subs[i].second;
    ASSERT_EQ(drive.size(), float32.size()) << subs[i + 1].second;
    std::size_t differing = 0;
    for (std::size_t f = 0; f < frame_count_; ++f) {
      if (std::memcmp(drive.data() + 24 + f * frame_bytes, float32.data() + 24 + f * frame_bytes,
                      frame_bytes) != 0)
        ++differing;
    }
    EXPECT_EQ(differing, 0u) << subs[i + 1].second << ": drive frames not the float32 ones";
    // Not trivially equal: the take moves the face.
    EXPECT_NE(float32.compare(24, frame_bytes, float32, 24 + (frame_count_ / 2) * frame_bytes,
                              frame_bytes),
              0);
  }
}

TEST_F(ReplayTest, AStalledSubscriberLosesTheOthersNothingAndIsCountedWithBoundedMemory) {
  register_rigs();
  constexpr int kLoops = 3;
  // A subscriber of both rigs that never reads, with a small receive buffer.
  client::Client stalled(connect_options("stalled", 16 * 1024));
  std::vector<std::uint32_t> ids;
  for (const v1::RigInfo& rig : control_->list_rigs()) ids.push_back(rig.rig_id());
  stalled.subscribe(ids, v1::VERTEX_ENCODING_FLOAT32);

  std::vector<std::pair<Child*, std::string>> subs;
  const std::size_t frames = kLoops * frame_count_;
  for (const RigData& rig : rigs_) {
    const std::string name = "stall_" + rig.name;
    Child& sub = spawn({FACERELAY_SUB_EXE, "--connect", tcp_address(), "--rig", rig.name,
                        "--frames", std::to_string(frames), "--idle-timeout", "15", "--json",
                        (dir_ / (name + ".json")).string(), "--name", name, "--quiet"},
                       name);
    ASSERT_TRUE(sub.await_output(std::regex("subscribed to"), 10s)) << sub.describe();
    subs.emplace_back(&sub, name);
  }
  const std::uint64_t rss_before = vm_rss_kib(daemon_->pid());
  Child& replay =
      spawn(replay_args("--udp", 23, {"--loops", std::to_string(kLoops)}), "replay_stall");
  ASSERT_EQ(replay.wait_for(60s), std::optional<int>(0)) << replay.describe();
  for (auto& [sub, name] : subs) {
    ASSERT_EQ(sub->wait_for(30s), std::optional<int>(0)) << sub->describe();
    const nlohmann::json j = nlohmann::json::parse(slurp(dir_ / (name + ".json")));
    EXPECT_EQ(j.at("rigs")[0].at("frames").get<std::size_t>(), frames) << name;
    EXPECT_EQ(j.at("rigs")[0].at("gaps").get<std::size_t>(), 0u) << name;
    EXPECT_EQ(j.at("server_dropped").get<std::size_t>(), 0u) << name;
    std::cout << name << " beside a stalled subscriber: " << j.at("rigs")[0].dump() << "\n";
  }
  const std::uint64_t rss_after = vm_rss_kib(daemon_->pid());
  const v1::GetStatsResult stats = control_->stats();
  const v1::SubscriberStats* s = subscriber_stats(stats, "stalled");
  ASSERT_NE(s, nullptr);
  // Both rigs' frames went to it: most were dropped, the queue holds the newest only.
  const std::uint64_t produced = 2 * frames;
  EXPECT_GT(s->frames_dropped(), produced / 2);
  EXPECT_LE(s->frames_sent() + s->frames_dropped() + s->queue_depth(), produced);
  // Unbounded, the stalled queue would hold every frame it was not sent: about
  // produced × 26,719 × 12 bytes (over 300 MB here).
  const double frame_mib = 26719.0 * 12.0 / (1024.0 * 1024.0);
  std::cout << "daemon VmRSS " << rss_before / 1024 << " MiB before, " << rss_after / 1024
            << " MiB after; stalled subscriber: " << s->frames_sent() << " sent, "
            << s->frames_dropped() << " dropped, queue " << s->queue_depth() << " (unbounded it "
            << "would hold about " << static_cast<int>(s->frames_dropped() * frame_mib)
            << " MiB)\n";
  EXPECT_LT(rss_after, rss_before + 64 * 1024)
      << "the daemon grew by " << (rss_after - rss_before) / 1024 << " MiB";
}

TEST_F(ReplayTest, BadInputIsCountedOrAnsweredAndTheStreamGoesOn) {
  register_rigs();
  constexpr std::uint32_t kSource = 24;
  // The replay registers, binds and calibrates, and streams the first frames.
  Child& replay = spawn(
      replay_args("--udp", kSource, {"--frame-count", "5", "--as-fast-as-possible"}), "replay_bad");
  ASSERT_EQ(replay.wait_for(30s), std::optional<int>(0)) << replay.describe();

  client::Client sub(connect_options("bad-input-sub"));
  const std::optional<v1::RigInfo> rig = sub.find_rig("target_a");
  ASSERT_TRUE(rig);
  sub.subscribe(std::array{rig->rig_id()}, v1::VERTEX_ENCODING_FLOAT32);

  const Take take = read_c3d(take_);
  const v1::StreamDescription description = client::stream_description(take, kSource, "bad");
  client::UdpSourceOptions u;
  u.port = udp_port_;
  client::UdpSource source(u, description);
  v1::MarkerFrame frame;
  std::uint64_t sequence = 100;
  client::ReceivedFrame received;
  const auto good_frame_arrives = [&](std::size_t f) {
    client::marker_frame(take, f, description, ++sequence, client::realtime_ns(), frame);
    source.send(frame);
    const bool ok = sub.receive_frame(received, 10s);
    EXPECT_TRUE(ok) << "no frame after bad input";
    EXPECT_EQ(received.message.source_sequence(), sequence);
    return ok;
  };
  ASSERT_TRUE(good_frame_arrives(10));
  const v1::GetStatsResult before = control_->stats();
  const std::uint64_t received_before = source_stats(before, kSource)->frames_received();
  const std::uint64_t malformed_before = source_stats(before, 0)->datagrams_malformed();
  const std::uint64_t invalid_before = source_stats(before, kSource)->markers_invalid();

  // A datagram that is not a Datagram.
  source.send_datagram(std::string("\xff\xff\xff\xff not protobuf", 17));
  EXPECT_TRUE(eventually([&] {
    return source_stats(control_->stats(), 0)->datagrams_malformed() == malformed_before + 1;
  }));
  ASSERT_TRUE(good_frame_arrives(11));

  // A frame with the wrong marker count: dropped, nothing applied for it.
  client::marker_frame(take, 12, description, ++sequence, client::realtime_ns(), frame);
  const std::vector<float> three_markers(9, 1.0f);
  wire::pack_markers(three_markers, frame);
  source.send(frame);
  EXPECT_FALSE(sub.receive_frame(received, 300ms)) << "a frame of 3 markers was applied";
  ASSERT_TRUE(good_frame_arrives(13));
  EXPECT_EQ(source_stats(control_->stats(), kSource)->frames_received(), received_before + 2)
      << "the wrong-count frame was taken as received";

  // NaN positions on markers flagged valid: used as missing (counted), the frame applied.
  client::marker_frame(take, 14, description, ++sequence, client::realtime_ns(), frame);
  std::string& positions = *frame.mutable_positions();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t m : {3u, 7u}) std::memcpy(&positions[12 * m + 4], &nan, sizeof nan);
  source.send(frame);
  ASSERT_TRUE(sub.receive_frame(received, 10s));
  EXPECT_EQ(received.message.source_sequence(), sequence);
  EXPECT_TRUE(std::all_of(received.positions.begin(), received.positions.end(),
                          [](float x) { return std::isfinite(x); }));
  EXPECT_TRUE(eventually([&] {
    return source_stats(control_->stats(), kSource)->markers_invalid() >= invalid_before + 2;
  }));

  // Requests naming an unknown rig: answered NOT_FOUND, the connection goes on.
  v1::Request r;
  r.mutable_subscribe()->add_rig_ids(9999);
  r.mutable_subscribe()->set_encoding(v1::VERTEX_ENCODING_FLOAT32);
  v1::Reply reply = control_->call(r);
  EXPECT_EQ(reply.status(), v1::STATUS_CODE_NOT_FOUND);
  EXPECT_NE(reply.message().find("9999"), std::string::npos) << reply.message();
  r.Clear();
  r.mutable_bind_source()->set_source_id(kSource);
  r.mutable_bind_source()->add_rig_ids(9999);
  EXPECT_EQ(control_->call(r).status(), v1::STATUS_CODE_NOT_FOUND);
  r.Clear();
  r.mutable_unregister_rig()->set_rig_id(9999);
  EXPECT_EQ(control_->call(r).status(), v1::STATUS_CODE_NOT_FOUND);
  ASSERT_TRUE(good_frame_arrives(15));
  EXPECT_EQ(control_->list_rigs().size(), 2u);
}

TEST_F(ReplayTest, ARestartedDaemonKeepsItsRegistryAndStreamingResumes) {
  constexpr std::uint32_t kSource = 24;
  const fs::path state = dir_ / "state_restart";
  fs::remove_all(state);
  stop_daemon();
  start_daemon(state);
  // First run: register, calibrate and bind through a replay of a few frames.
  Child& first = spawn(replay_args("--udp", kSource, {"--frame-count", "10"}), "replay_restart_1");
  ASSERT_EQ(first.wait_for(30s), std::optional<int>(0)) << first.describe();
  const std::vector<v1::RigInfo> before = control_->list_rigs();
  ASSERT_EQ(before.size(), rigs_.size());

  stop_daemon();
  start_daemon(state);
  const std::vector<v1::RigInfo> after = control_->list_rigs();
  ASSERT_EQ(after.size(), before.size());
  for (std::size_t i = 0; i < after.size(); ++i) {
    EXPECT_EQ(after[i].rig_id(), before[i].rig_id());
    EXPECT_EQ(after[i].name(), before[i].name());
    EXPECT_EQ(after[i].vertex_count(), before[i].vertex_count());
    EXPECT_TRUE(after[i].is_calibrated()) << after[i].name();
    EXPECT_EQ(after[i].source_id(), kSource) << after[i].name();
  }
  // Second run: the source only streams (no register, calibrate or bind); the restored
  // calibration and binding give the same frames as the offline reference.
  const std::string name = "restart_target_a_float32";
  Child& sub = start_sub(rigs_[0], "float32", name);
  Child& second = spawn({FACERELAY_REPLAY_EXE, "--take", take_.string(), "--udp", udp_address(),
                         "--source-id", std::to_string(kSource), "--speed", "0.5"},
                        "replay_restart_2");
  ASSERT_EQ(second.wait_for(30s), std::optional<int>(0)) << second.describe();
  check_sub(sub, rigs_[0], name, false);
}

}  // namespace
}  // namespace facerelay
