// Tests of the daemon's NatNet client (server/natnet_client.h) and its mapping file
// (server/natnet_mapping.h), against a fake NatNet server on loopback written here with
// the packet encoder: the handshake, the frames into Ingest (units, validity, sequence,
// timestamps), every bad-input reason, staleness and resumption. Waits are bounded;
// nothing asserts on time.

#include "server/natnet_client.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>

#include "proto/wire/natnet_packet.h"
#include "server/bad_input.h"
#include "server/ingest.h"
#include "server/natnet_mapping.h"
#include "server/options.h"
#include "test_data.h"

namespace {

namespace fs = std::filesystem;
namespace natnet = facerelay::wire::natnet;
using namespace facerelay::server;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

template <class Condition>
bool eventually(Condition condition, std::chrono::milliseconds timeout = 5s) {
  const Clock::time_point deadline = Clock::now() + timeout;
  while (Clock::now() < deadline) {
    if (condition()) return true;
    std::this_thread::sleep_for(5ms);
  }
  return condition();
}

fs::path write_file(const std::string& name, const std::string& text) {
  const fs::path path = facerelay::test::scratch_dir("natnet_client_test") / name;
  std::ofstream(path) << text;
  return path;
}

/// A UDP socket on 127.0.0.1, ephemeral port: the fake server (or a foreign sender).
class FakeServer {
 public:
  FakeServer() {
    fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t n = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &n);
    port_ = ntohs(a.sin_port);
  }
  ~FakeServer() { ::close(fd_); }
  std::uint16_t port() const { return port_; }

  /// The next request's message id (and remembers its sender), or none within `timeout`.
  std::optional<natnet::MessageId> receive(std::chrono::milliseconds timeout = 3s) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return std::nullopt;
    char buffer[2048];
    socklen_t n = sizeof client_;
    const ssize_t got =
        ::recvfrom(fd_, buffer, sizeof buffer, 0, reinterpret_cast<sockaddr*>(&client_), &n);
    natnet::Packet packet;
    if (got < 0 || natnet::decode_packet(std::string_view(buffer, static_cast<std::size_t>(got)),
                                         packet) != natnet::DecodeStatus::kOk) {
      return std::nullopt;
    }
    return packet.id;
  }
  /// Waits for a request of `id`, skipping others (keep-alives); false within `timeout`.
  bool await(natnet::MessageId id, std::chrono::milliseconds timeout = 5s) {
    const Clock::time_point deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      if (receive(100ms) == id) return true;
    }
    return false;
  }
  void drain() {
    while (receive(0ms)) {
    }
  }
  /// Sends to the client (the last sender), or to `port` on loopback.
  void send(const std::string& bytes, std::uint16_t port = 0) {
    sockaddr_in to = client_;
    if (port != 0) {
      to.sin_family = AF_INET;
      to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      to.sin_port = htons(port);
    }
    ::sendto(fd_, bytes.data(), bytes.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
  }

 private:
  int fd_ = -1;
  std::uint16_t port_ = 0;
  sockaddr_in client_{};
};

natnet::ServerInfo server_info(natnet::Version version) {
  natnet::ServerInfo info;
  info.application_name = "FakeMotive";
  info.natnet_version = version;
  return info;
}

// Three markers of set "Face" (model 1), named in the mapping by stage name, plus one by id.
const char* const kMapping = R"({
  "format": "facerelay-natnet-mapping", "source_name": "stage", "unit": "cm",
  "frame_rate_hz": 120,
  "markers": [
    {"stage": "Face:Chin", "layout": "chin"},
    {"stage": "Nose", "layout": "nose"},
    {"stage": "Face:Brow", "layout": "brow"},
    {"id": 131073, "layout": "prop"}
  ]
})";

natnet::FrameOfData frame_of(std::int32_t number, float offset_m) {
  natnet::FrameOfData f;
  f.frame_number = number;
  const auto marker = [&](std::uint16_t model, std::uint16_t member, float x, std::int16_t params) {
    natnet::LabeledMarker m;
    m.id = natnet::labeled_marker_id(model, member);
    m.x_m = x + offset_m;
    m.y_m = 1.5f;
    m.z_m = -0.25f;
    m.params = params;
    f.labeled_markers.push_back(m);
  };
  marker(1, 1, 0.10f, 0);     // Face:Chin
  marker(1, 2, 0.20f, 0);     // Face:Nose
  marker(1, 3, 0.30f, 0x01);  // Face:Brow, occluded
  marker(2, 1, 0.40f, 0);     // id 131073
  marker(7, 7, 9.0f, 0);      // not mapped
  f.timecode = (10u << 24) | (20u << 16) | (30u << 8) | 12u;
  f.timecode_subframe = 1;
  f.timestamp_s = 42.5 + number;
  return f;
}

class NatnetClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ingest_ = std::make_unique<Ingest>(bad_input_, [this](const auto& sample) {
      std::lock_guard lock(mutex_);
      samples_.push_back(sample);
    });
    work_.emplace(io_.get_executor());
    thread_ = std::thread([this] { io_.run(); });
  }
  void TearDown() override {
    if (client_) client_->stop();
    work_.reset();
    io_.stop();
    thread_.join();
  }

  void start_client(std::chrono::milliseconds stale = 1000ms, const char* mapping = kMapping) {
    NatnetClientOptions o;
    o.server_address = "127.0.0.1";
    o.command_port = server_.port();
    o.local_address = "127.0.0.1";
    o.source_id = 77;
    o.stale_timeout = stale;
    o.command_interval = 50ms;
    o.mapping = read_natnet_mapping(write_file("mapping.json", mapping));
    client_ = std::make_unique<NatnetClient>(io_, o, *ingest_, bad_input_);
    client_->start();
  }

  // Connect, describe, define: the client is ready for frames.
  void handshake(natnet::Version version = {4, 1, 0, 0}) {
    ASSERT_TRUE(server_.await(natnet::MessageId::kConnect)) << "no NAT_CONNECT";
    server_.send(natnet::encode_server_info(server_info(version)));
    ASSERT_TRUE(server_.await(natnet::MessageId::kRequestModelDef)) << "no NAT_REQUEST_MODELDEF";
    natnet::ModelDefinitions d;
    d.marker_sets = {{"Face", {"Chin", "Nose", "Brow"}}, {"all", {"Chin", "Nose", "Brow"}}};
    server_.send(natnet::encode_model_definitions(d, version));
    ASSERT_TRUE(eventually([&] {
      v1_stats_ = {};
      ingest_->add_stats(v1_stats_);
      for (const auto& s : v1_stats_.sources())
        if (s.source_id() == 77) return true;
      return false;
    })) << "the source was not described";
  }

  std::size_t sample_count() {
    std::lock_guard lock(mutex_);
    return samples_.size();
  }
  std::shared_ptr<const MarkerSample> sample(std::size_t i) {
    std::lock_guard lock(mutex_);
    return samples_.at(i);
  }
  std::uint64_t count(BadInput reason) const { return bad_input_.count(reason); }

  FakeServer server_;
  BadInputCounters bad_input_;
  std::unique_ptr<Ingest> ingest_;
  boost::asio::io_context io_;
  std::optional<boost::asio::executor_work_guard<boost::asio::io_context::executor_type>> work_;
  std::thread thread_;
  std::unique_ptr<NatnetClient> client_;
  facerelay::v1::GetStatsResult v1_stats_;
  std::mutex mutex_;
  std::vector<std::shared_ptr<const MarkerSample>> samples_;
};

TEST_F(NatnetClientTest, FramesOfEveryVersionArriveInTheMappingsOrderAndUnit) {
  std::int32_t number = 0;
  for (const natnet::Version version :
       {natnet::Version{3, 0, 0, 0}, {3, 1, 0, 0}, {4, 0, 0, 0}, {4, 1, 0, 0}}) {
    SCOPED_TRACE(natnet::version_name(version));
    if (client_) client_->stop();
    server_.drain();
    start_client();
    handshake(version);
    // Frame numbers rise over the versions: the source (and its sequence) stays.
    number += 1000;
    const std::size_t before = sample_count();
    server_.send(natnet::encode_frame_of_data(frame_of(number, 0.0f), version));
    server_.send(natnet::encode_frame_of_data(frame_of(number + 1, 0.01f), version));
    ASSERT_TRUE(eventually([&] { return sample_count() >= before + 2; }));
    const MarkerSample& s = *sample(before + 1);
    ASSERT_EQ(s.description->marker_names,
              (std::vector<std::string>{"chin", "nose", "brow", "prop"}));
    EXPECT_EQ(s.description->units, facerelay::Units::Centimetres);
    EXPECT_EQ(s.sequence, static_cast<std::uint64_t>(number + 1));
    EXPECT_DOUBLE_EQ(s.source_time_s, 42.5 + number + 1);
    EXPECT_EQ(s.timecode.hours(), 10u);
    EXPECT_EQ(s.timecode.minutes(), 20u);
    EXPECT_EQ(s.timecode.seconds(), 30u);
    EXPECT_EQ(s.timecode.frames(), 12u);
    EXPECT_GT(s.capture_time_ns, 0u);
    // Metres to centimetres; the occluded brow invalid.
    EXPECT_EQ(s.validity, (std::vector<std::uint8_t>{1, 1, 0, 1}));
    EXPECT_FLOAT_EQ(s.positions[0], (0.10f + 0.01f) * 100.0f);
    EXPECT_FLOAT_EQ(s.positions[1], 150.0f);
    EXPECT_FLOAT_EQ(s.positions[2], -25.0f);
    EXPECT_FLOAT_EQ(s.positions[3], (0.20f + 0.01f) * 100.0f);
    EXPECT_FLOAT_EQ(s.positions[9], (0.40f + 0.01f) * 100.0f);
    EXPECT_EQ(client_->frames_in(), 2u);
    EXPECT_TRUE(client_->is_up());
  }
}

TEST_F(NatnetClientTest, BadInputIsCountedByReasonAndTheStreamGoesOn) {
  start_client();
  ASSERT_TRUE(server_.await(natnet::MessageId::kConnect));
  const natnet::Version v{4, 1, 0, 0};
  // A frame before the server's description.
  server_.send(natnet::encode_frame_of_data(frame_of(1, 0.0f), v));
  ASSERT_TRUE(eventually([&] { return count(BadInput::kNatnetUndescribed) == 1; }));
  // A server of an unsupported version is refused; a supported one is kept.
  server_.send(natnet::encode_server_info(server_info({5, 0, 0, 0})));
  ASSERT_TRUE(eventually([&] { return count(BadInput::kNatnetWrongVersion) == 1; }));
  server_.send(natnet::encode_server_info(server_info(v)));
  ASSERT_TRUE(server_.await(natnet::MessageId::kRequestModelDef));
  natnet::ModelDefinitions d;
  d.marker_sets = {{"Face", {"Chin", "Nose", "Brow"}}};
  server_.send(natnet::encode_model_definitions(d, v));
  const std::string good = natnet::encode_frame_of_data(frame_of(2, 0.0f), v);
  server_.send(good);
  ASSERT_TRUE(eventually([&] { return sample_count() == 1; }));

  server_.send(std::string("\x07\x00", 2));       // short
  server_.send(good.substr(0, good.size() / 2));  // truncated
  std::string wrong_count = good;
  const std::int32_t absurd = -5;
  std::memcpy(wrong_count.data() + 8, &absurd, 4);  // marker set count
  server_.send(wrong_count);
  std::string unknown = good;
  unknown[0] = '\x63';  // message id 99
  server_.send(unknown);
  FakeServer foreign;  // another port
  foreign.send(natnet::encode_frame_of_data(frame_of(3, 0.0f), v), client_->command_socket_port());
  natnet::FrameOfData nan_frame = frame_of(4, 0.0f);
  nan_frame.labeled_markers[0].y_m = std::numeric_limits<float>::quiet_NaN();
  server_.send(natnet::encode_frame_of_data(nan_frame, v));
  ASSERT_TRUE(eventually([&] { return sample_count() == 2; }));

  EXPECT_EQ(count(BadInput::kNatnetShort), 1u);
  EXPECT_EQ(count(BadInput::kNatnetTruncated), 1u);
  EXPECT_EQ(count(BadInput::kNatnetWrongCount), 1u);
  EXPECT_EQ(count(BadInput::kNatnetUnknownMessage), 1u);
  EXPECT_EQ(count(BadInput::kNatnetForeignSender), 1u);
  EXPECT_EQ(count(BadInput::kNanPositions), 1u);
  const MarkerSample& s = *sample(1);
  EXPECT_EQ(s.sequence, 4u);  // the foreign frame 3 never came in
  EXPECT_EQ(s.validity[0], 0) << "the NaN marker is used as invalid";
  EXPECT_EQ(s.validity[1], 1);
  EXPECT_EQ(client_->frames_in(), 2u);
}

TEST_F(NatnetClientTest, AServerThatStopsIsStaleAndComesBackWhenItResumes) {
  start_client(150ms);
  handshake();
  const natnet::Version v{4, 1, 0, 0};
  server_.send(natnet::encode_frame_of_data(frame_of(10, 0.0f), v));
  ASSERT_TRUE(eventually([&] { return client_->is_up(); }));
  // Silence: stale, and the client connects again.
  ASSERT_TRUE(eventually([&] { return !client_->is_up(); }));
  ASSERT_TRUE(server_.await(natnet::MessageId::kConnect)) << "no NAT_CONNECT while stale";
  MetricsText metrics;
  client_->add_metrics(metrics);
  // Resumes without answering the connect (a paused Motive): frames decode with the known
  // version and arrive again.
  server_.send(natnet::encode_frame_of_data(frame_of(11, 0.0f), v));
  ASSERT_TRUE(eventually([&] { return client_->is_up() && sample_count() == 2; }));
  EXPECT_EQ(sample(1)->sequence, 11u);
  EXPECT_EQ(count(BadInput::kNatnetUndescribed), 0u);
  MetricsText after;
  client_->add_metrics(after);
  EXPECT_NE(metrics.text().find("facerelay_natnet_server_up{server=\"127.0.0.1:" +
                                std::to_string(server_.port()) + "\"} 0"),
            std::string::npos)
      << metrics.text();
  EXPECT_NE(after.text().find("facerelay_natnet_stale_total{server=\"127.0.0.1:" +
                              std::to_string(server_.port()) + "\"} 1"),
            std::string::npos)
      << after.text();
}

// A mapping of ids only needs no model definitions: the client never asks for them.
TEST_F(NatnetClientTest, AMappingOfIdsOnlyNeedsNoModelDefinitions) {
  start_client(1000ms, R"({"format": "facerelay-natnet-mapping", "unit": "mm",
    "markers": [{"id": 131073, "layout": "prop"}, {"id": 65537, "layout": "chin"}]})");
  ASSERT_TRUE(server_.await(natnet::MessageId::kConnect));
  const natnet::Version v{3, 1, 0, 0};
  server_.send(natnet::encode_server_info(server_info(v)));
  ASSERT_TRUE(server_.await(natnet::MessageId::kKeepAlive));
  server_.send(natnet::encode_frame_of_data(frame_of(5, 0.0f), v));
  ASSERT_TRUE(eventually([&] { return sample_count() == 1; }));
  const MarkerSample& s = *sample(0);
  EXPECT_EQ(s.description->marker_names, (std::vector<std::string>{"prop", "chin"}));
  EXPECT_FLOAT_EQ(s.positions[0], 400.0f);  // 0.40 m in mm
  EXPECT_FLOAT_EQ(s.positions[3], 100.0f);
  EXPECT_EQ(count(BadInput::kNatnetUndescribed), 0u);
}

// Multicast: frames sent to the group on the data port arrive; the handshake still goes
// over the command port. Skipped where loopback cannot carry multicast.
TEST_F(NatnetClientTest, MulticastFramesArriveOnTheDataPort) {
  NatnetClientOptions o;
  o.server_address = "127.0.0.1";
  o.command_port = server_.port();
  o.local_address = "127.0.0.1";
  o.multicast_group = "239.255.42.99";
  o.data_port = 0;
  o.source_id = 77;
  o.command_interval = 50ms;
  o.mapping = read_natnet_mapping(write_file("mapping.json", kMapping));
  try {
    client_ = std::make_unique<NatnetClient>(io_, o, *ingest_, bad_input_);
  } catch (const boost::system::system_error& e) {
    GTEST_SKIP() << "no multicast on loopback here: " << e.what();
  }
  ASSERT_NE(client_->data_socket_port(), 0);
  client_->start();
  handshake();
  // The frame goes to the group from another socket, out of the loopback interface.
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  in_addr loopback{};
  loopback.s_addr = htonl(INADDR_LOOPBACK);
  ::setsockopt(fd, IPPROTO_IP, IP_MULTICAST_IF, &loopback, sizeof loopback);
  const unsigned char loop = 1;
  ::setsockopt(fd, IPPROTO_IP, IP_MULTICAST_LOOP, &loop, sizeof loop);
  sockaddr_in group{};
  group.sin_family = AF_INET;
  group.sin_port = htons(client_->data_socket_port());
  ::inet_pton(AF_INET, "239.255.42.99", &group.sin_addr);
  const std::string frame = natnet::encode_frame_of_data(frame_of(21, 0.0f), {4, 1, 0, 0});
  const bool arrived = eventually(
      [&] {
        ::sendto(fd, frame.data(), frame.size(), 0, reinterpret_cast<sockaddr*>(&group),
                 sizeof group);
        return sample_count() > 0;
      },
      2s);
  ::close(fd);
  if (!arrived) GTEST_SKIP() << "this host's loopback does not deliver multicast";
  EXPECT_EQ(sample(0)->sequence, 21u);
  EXPECT_EQ(count(BadInput::kNatnetForeignSender), 0u);
}

TEST(NatnetMapping, ReadsTheFileAndResolvesStageNames) {
  const NatnetMapping m = read_natnet_mapping(write_file("ok.json", kMapping));
  EXPECT_EQ(m.source_name, "stage");
  EXPECT_EQ(m.units, facerelay::Units::Centimetres);
  EXPECT_EQ(m.frame_rate_hz, 120.0);
  ASSERT_EQ(m.markers.size(), 4u);
  EXPECT_EQ(m.markers[3].id, std::optional<std::int32_t>(131073));
  natnet::ModelDefinitions d;
  d.marker_sets = {{"Body", {"Nose"}}, {"Face", {"Chin", "Brow"}}, {"all", {"Nose", "Chin"}}};
  std::vector<std::string> unresolved;
  const auto ids = resolve_natnet_ids(m, d, unresolved);
  EXPECT_EQ(ids[0], natnet::labeled_marker_id(2, 1));  // Face:Chin
  EXPECT_EQ(ids[1], natnet::labeled_marker_id(1, 1));  // Nose, only in Body (not "all")
  EXPECT_EQ(ids[2], natnet::labeled_marker_id(2, 2));  // Face:Brow
  EXPECT_EQ(ids[3], 131073);
  EXPECT_TRUE(unresolved.empty());
  d.marker_sets = {{"Face", {"Chin"}}, {"Other", {"Nose"}}, {"More", {"Nose"}}};
  const auto partly = resolve_natnet_ids(m, d, unresolved);
  EXPECT_FALSE(partly[1].has_value());  // Nose is in two sets
  EXPECT_FALSE(partly[2].has_value());  // Face:Brow is in none
  ASSERT_EQ(unresolved.size(), 2u);
  EXPECT_NE(unresolved[0].find("several"), std::string::npos) << unresolved[0];
  EXPECT_NE(unresolved[1].find("Face, Other, More"), std::string::npos) << unresolved[1];
}

TEST(NatnetMapping, BrokenFilesAreRefusedWithTheCause) {
  const auto refused = [](const std::string& name, const std::string& text,
                          const std::string& cause) {
    try {
      read_natnet_mapping(write_file(name, text));
      ADD_FAILURE() << name << " was accepted";
    } catch (const NatnetMappingError& e) {
      EXPECT_NE(std::string(e.what()).find(cause), std::string::npos) << e.what();
    }
  };
  const std::string head = R"({"format": "facerelay-natnet-mapping", "unit": "mm", )";
  refused("json.json", "{", "not JSON");
  refused("format.json", R"({"unit": "mm", "markers": []})", "format");
  refused("unit.json",
          head.substr(0, head.find("\"unit\"")) +
              R"("unit": "ft", "markers": [{"id": 1, "layout": "a"}]})",
          "'ft'");
  refused("empty.json", head + R"("markers": []})", "non-empty");
  refused("both.json", head + R"("markers": [{"id": 1, "stage": "x", "layout": "a"}]})", "one of");
  refused("twice.json",
          head + R"("markers": [{"id": 1, "layout": "a"}, {"id": 2, "layout": "a"}]})",
          "mapped twice");
  refused("key.json", head + R"("markers": [{"id": 1, "layout": "a", "colour": 3}]})", "colour");
  const fs::path layout = facerelay::test::data_path("ict-facekit/markers/animface41.json");
  refused(
      "layout.json",
      head + R"("layout_file": ")" + layout.string() +
          R"(", "markers": [{"stage": "Chin", "layout": "Chin"}, {"stage": "X", "layout": "Chinn"}]})",
      "'Chinn' is no marker of layout 'animface41'");
}

TEST(NatnetOptions, EveryOptionHasAFlagAndAKey) {
  const auto parsed =
      parse_command_line({"--natnet-server", "10.0.0.5:1600", "--natnet-mapping", "m.json",
                          "--natnet-multicast-group", "239.255.42.99", "--natnet-data-port", "1611",
                          "--natnet-source-id", "9", "--natnet-stale-timeout-ms", "250"});
  const ServerOptions& o = parsed.options;
  EXPECT_EQ(o.natnet_server, "10.0.0.5:1600");
  EXPECT_EQ(o.natnet_mapping, fs::path("m.json"));
  EXPECT_EQ(o.natnet_multicast_group, "239.255.42.99");
  EXPECT_EQ(o.natnet_data_port, 1611);
  EXPECT_EQ(o.natnet_source_id, 9u);
  EXPECT_EQ(o.natnet_stale_timeout, 250ms);
  ServerOptions from_file = ServerOptions::defaults();
  apply_config_file(write_file("natnet.conf", "natnet_server = 127.0.0.1\nnatnet_source_id = 12\n"),
                    from_file);
  EXPECT_EQ(from_file.natnet_server, "127.0.0.1");
  EXPECT_EQ(from_file.natnet_source_id, 12u);
  EXPECT_THROW(parse_command_line({"--natnet-source-id", "0"}), OptionsError);
  const ServerOptions defaults = ServerOptions::defaults();
  EXPECT_TRUE(defaults.natnet_server.empty());
  EXPECT_EQ(defaults.natnet_data_port, 1511);
  EXPECT_EQ(defaults.natnet_stale_timeout, 1000ms);
}

}  // namespace
