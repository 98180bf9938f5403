// The client library against the real server in-process on 127.0.0.1 with ephemeral
// ports, the TestRemapStage double as rig (vertices = rest + mean marker motion, exact in
// float for the small integer motions used here). Every wait is bounded.

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>

#include "clients/lib/client.h"
#include "clients/lib/marker_source.h"
#include "clients/lib/take_frames.h"
#include "core/errors.h"
#include "core/take.h"
#include "proto/wire/marker_packing.h"
#include "proto/wire/vertex_encoding.h"
#include "server/daemon.h"
#include "server/options.h"
#include "test_data.h"
#include "tests/eventually.h"
#include "tests/server/test_remap_stage.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using client::Client;
using client::ConnectOptions;
using client::ReceivedFrame;

constexpr std::uint32_t kSourceId = 11;
constexpr std::size_t kVertexCount = 5000;
const std::vector<std::string> kRigMarkers = {"a", "b", "c", "d"};

// A take of `frames` frames of markers a, b, c, d (and `extra` more, named x0, x1, ...):
// frame k is the neutral (small integers) moved by (k, -k, k / 2) on every marker.
Take small_take(std::size_t frames, std::size_t extra = 0) {
  Take take;
  take.rate_hz = 120.0;
  take.units = Units::Centimetres;
  take.marker_names = kRigMarkers;
  for (std::size_t i = 0; i < extra; ++i) take.marker_names.push_back("x" + std::to_string(i));
  const std::size_t M = take.marker_count();
  for (std::size_t k = 0; k < frames; ++k) {
    take.timestamps_s.push_back(static_cast<double>(k) / take.rate_hz);
    Timecode tc;
    tc.hours = 1;
    tc.minutes = 2;
    tc.seconds = 3;
    tc.frames = static_cast<int>(k % 60);
    tc.subframe = 0.25;
    take.timecodes.push_back(tc);
    take.frame_valid.push_back(1);
    for (std::size_t m = 0; m < M; ++m) {
      const double d = static_cast<double>(k);
      take.positions.emplace_back(3.0 * m - 4.0 + d, 3.0 * m - 3.0 - d, 3.0 * m - 2.0 + 0.5 * d);
      take.valid.push_back(1);
    }
  }
  take.check();
  return take;
}

// The double's output for frame k of small_take after calibrating on frame 0.
std::vector<float> expected_vertices(std::size_t k) {
  const float d[3] = {static_cast<float>(k), -static_cast<float>(k), 0.5f * static_cast<float>(k)};
  std::vector<float> v(3 * kVertexCount);
  for (std::size_t i = 0; i < kVertexCount; ++i) {
    for (std::size_t a = 0; a < 3; ++a) v[3 * i + a] = test::rest_coordinate(i, a) + d[a];
  }
  return v;
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

using test::eventually;

// A port nothing listens on: bound, then closed.
std::uint16_t unused_port() {
  boost::asio::io_context io;
  boost::asio::ip::tcp::acceptor acceptor(
      io, boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), 0));
  return acceptor.local_endpoint().port();
}

class ClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    spdlog::set_level(spdlog::level::warn);
    rig_path_ = test::scratch_dir("facerelay_client_test") / "rig.txt";
    std::ofstream rig(rig_path_);
    rig << "vertices " << kVertexCount << "\nmarkers";
    for (const std::string& m : kRigMarkers) rig << ' ' << m;
    rig << '\n';
    rig.close();

    server::ServerOptions options = server::ServerOptions::defaults();
    options.marker_filter = server::MarkerFilter::none;  // exact values (ingest_test: the filter)
    options.bind_address = "127.0.0.1";
    options.udp_port = 0;
    options.tcp_port = 0;
    options.metrics_port = 0;
    options.worker_threads = 2;
    options.subscriber_queue_depth = 8;
    options.rig_directory = rig_path_.parent_path();
    server_ = std::make_unique<server::Server>(options, test::load_test_rig);
    stopped_ = std::async(std::launch::async, [s = server_.get()] { s->run(); });
  }

  void TearDown() override {
    server_->stop();
    if (stopped_.wait_for(10s) != std::future_status::ready) {
      ADD_FAILURE() << "the server did not stop within 10 s";
      (void)server_.release();
      std::abort();
    }
    stopped_.get();
    server_.reset();
  }

  ConnectOptions connect_options(const std::string& name) const {
    ConnectOptions o;
    o.host = "127.0.0.1";
    o.port = server_->tcp_port();
    o.client_name = name;
    o.timeout = 5s;
    return o;
  }

  client::UdpSourceOptions udp_options() const {
    client::UdpSourceOptions o;
    o.host = "127.0.0.1";
    o.port = server_->udp_port();
    return o;
  }

  bool is_described(std::uint32_t source_id) {
    const v1::GetStatsResult stats = server_->stats();
    for (const v1::SourceStats& s : stats.sources()) {
      if (s.source_id() == source_id) return true;
    }
    return false;
  }

  std::uint64_t frames_received(std::uint32_t source_id) {
    const v1::GetStatsResult stats = server_->stats();
    for (const v1::SourceStats& s : stats.sources()) {
      if (s.source_id() == source_id) return s.frames_received();
    }
    return 0;
  }

  // Registers the double's rig and binds kSourceId to it.
  std::uint32_t register_and_bind(Client& control) {
    const v1::RegisterRigResult registered = control.register_rig("target_a", rig_path_);
    EXPECT_EQ(registered.vertex_count(), kVertexCount);
    const std::uint32_t id = registered.rig_id();
    control.bind_source(kSourceId, std::array{id});
    return id;
  }

  fs::path rig_path_;
  std::unique_ptr<server::Server> server_;
  std::future<void> stopped_;
};

TEST(ClientLibrary, ParseHostPort) {
  EXPECT_EQ(client::parse_host_port("127.0.0.1:7400"),
            std::make_pair(std::string("127.0.0.1"), std::uint16_t{7400}));
  EXPECT_EQ(client::parse_host_port("[::1]:9").first, "::1");
  EXPECT_EQ(client::parse_host_port("localhost:0", true).second, 0);
  EXPECT_THROW(client::parse_host_port("localhost:0"), std::invalid_argument);
  EXPECT_THROW(client::parse_host_port("localhost"), std::invalid_argument);
  EXPECT_THROW(client::parse_host_port("localhost:70000"), std::invalid_argument);
  EXPECT_THROW(client::parse_host_port("localhost:7x"), std::invalid_argument);
}

TEST(ClientLibrary, MarkerFrameFromATake) {
  Take take = small_take(3, 5);                 // 9 markers: two validity bytes
  take.valid[1 * take.marker_count() + 2] = 0;  // frame 1, marker c
  take.frame_valid[2] = 0;                      // frame 2 lost
  take.timecodes[1].reset();
  const v1::StreamDescription d = client::stream_description(take, 42, "small", 3);
  EXPECT_EQ(d.source_id(), 42u);
  EXPECT_EQ(d.revision(), 3u);
  EXPECT_EQ(d.source_name(), "small");
  ASSERT_EQ(d.marker_names_size(), 9);
  EXPECT_EQ(d.marker_names(4), "x0");
  EXPECT_EQ(d.unit(), v1::LENGTH_UNIT_CENTIMETER);
  EXPECT_EQ(d.frame_rate_hz(), 120.0);

  v1::MarkerFrame f;
  client::marker_frame(take, 0, d, 17, 123456789, f);
  EXPECT_EQ(f.source_id(), 42u);
  EXPECT_EQ(f.description_revision(), 3u);
  EXPECT_EQ(f.sequence(), 17u);
  EXPECT_EQ(f.capture_time_ns(), 123456789u);
  EXPECT_EQ(f.marker_count(), 9u);
  EXPECT_EQ(f.positions().size(), 9u * 12u);
  EXPECT_EQ(f.validity(), std::string("\xff\x01", 2));
  std::vector<float> positions(27);
  std::vector<std::uint8_t> valid(9);
  ASSERT_EQ(wire::unpack_markers(f, positions, valid), wire::UnpackStatus::kOk);
  EXPECT_EQ(positions[3 * 4 + 1], 9.0f);  // x0 = marker 4 at (8, 9, 10)
  ASSERT_TRUE(f.has_timecode());
  EXPECT_EQ(f.timecode().hours(), 1u);
  EXPECT_EQ(f.timecode().minutes(), 2u);
  EXPECT_EQ(f.timecode().seconds(), 3u);
  EXPECT_EQ(f.timecode().frames(), 0u);
  EXPECT_EQ(f.timecode().subframe(), 250u);
  EXPECT_EQ(f.timecode().subframes_per_frame(), 1000u);
  EXPECT_EQ(f.timecode().frame_rate(), 60u);

  client::marker_frame(take, 1, d, 18, 0, f);
  EXPECT_EQ(f.validity(), std::string("\xfb\x01", 2));
  EXPECT_FALSE(f.has_timecode());
  client::marker_frame(take, 2, d, 19, 0, f);
  EXPECT_EQ(f.validity(), std::string("\x00\x00", 2));

  EXPECT_THROW(client::marker_frame(take, 3, d, 20, 0, f), InvalidInputError);
  v1::StreamDescription other = d;
  other.add_marker_names("extra");
  EXPECT_THROW(client::marker_frame(take, 0, other, 20, 0, f), InvalidInputError);
  Take no_markers;
  EXPECT_THROW(client::stream_description(no_markers, 1, "none"), InvalidInputError);
}

TEST(ClientLibrary, DecodeVerticesChecksSizesAndEncodings) {
  const std::vector<float> rest = {1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f};
  const std::vector<float> moved = {1.5f, 2.0f, 2.0f, 4.0f, 5.25f, 6.0f};
  v1::VertexFrame frame;
  frame.set_vertex_count(2);
  frame.set_encoding(v1::VERTEX_ENCODING_FLOAT32);
  frame.mutable_payload()->resize(wire::float32_payload_size(2));
  wire::encode_float32(moved, std::as_writable_bytes(std::span(frame.mutable_payload()->data(),
                                                               frame.payload().size())));
  std::vector<float> out;
  client::decode_vertices(frame, {}, out);
  EXPECT_EQ(out, moved);

  frame.set_encoding(v1::VERTEX_ENCODING_DELTA_INT16);
  frame.mutable_payload()->resize(wire::delta_int16_payload_size(2));
  const wire::DeltaInt16Encoding e = wire::encode_delta_int16(
      moved, rest,
      std::as_writable_bytes(std::span(frame.mutable_payload()->data(), frame.payload().size())));
  frame.set_scale(e.scale);
  client::decode_vertices(frame, rest, out);
  ASSERT_EQ(out.size(), 6u);
  for (std::size_t i = 0; i < 6; ++i) EXPECT_NEAR(out[i], moved[i], e.scale / 2 + 1e-6f);
  EXPECT_THROW(client::decode_vertices(frame, {}, out), client::ProtocolError);

  frame.mutable_payload()->pop_back();
  EXPECT_THROW(client::decode_vertices(frame, rest, out), client::ProtocolError);
  frame.set_encoding(v1::VERTEX_ENCODING_UNSPECIFIED);
  EXPECT_THROW(client::decode_vertices(frame, rest, out), client::ProtocolError);
}

TEST(ClientLibrary, ConnectingToNothingIsAConnectionError) {
  ConnectOptions o;
  o.port = unused_port();
  o.timeout = 2s;
  EXPECT_THROW(Client{o}, client::ConnectionError);
}

TEST(ClientLibrary, APeerThatNeverWelcomesTimesOut) {
  boost::asio::io_context io;
  // Listening, never accepting: the kernel completes the handshake, nobody answers.
  boost::asio::ip::tcp::acceptor acceptor(
      io, boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), 0));
  ConnectOptions o;
  o.port = acceptor.local_endpoint().port();
  o.timeout = 200ms;
  const auto start = std::chrono::steady_clock::now();
  EXPECT_THROW(Client{o}, client::TimeoutError);
  EXPECT_LT(std::chrono::steady_clock::now() - start, 5s);
}

TEST_F(ClientTest, HelloIsWelcomed) {
  Client c(connect_options("client-test"));
  EXPECT_EQ(c.welcome().server_name(), "facerelayd");
  EXPECT_EQ(c.welcome().protocol_version(), wire::kProtocolVersion);
  EXPECT_GT(c.welcome().max_message_size(), 0u);
}

TEST_F(ClientTest, AFailedRequestThrowsItsStatusAndTheServersMessage) {
  Client c(connect_options("errors"));
  try {
    c.unregister_rig(999);
    FAIL() << "unregister_rig(999) did not throw";
  } catch (const client::RequestError& e) {
    EXPECT_EQ(e.status(), v1::STATUS_CODE_NOT_FOUND);
    EXPECT_FALSE(e.server_message().empty());
    EXPECT_NE(std::string(e.what()).find(e.server_message()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("NOT_FOUND"), std::string::npos) << e.what();
  }
  v1::Request r;
  r.mutable_unregister_rig()->set_rig_id(999);
  EXPECT_EQ(c.call(r).status(), v1::STATUS_CODE_NOT_FOUND);  // call() does not throw

  try {
    c.register_rig("missing", rig_path_.string() + ".absent");
    FAIL() << "registering a missing rig file did not throw";
  } catch (const client::RequestError& e) {
    EXPECT_NE(e.status(), v1::STATUS_CODE_OK);
    EXPECT_NE(e.server_message().find(".absent"), std::string::npos) << e.server_message();
  }
  EXPECT_THROW(c.subscribe(std::array{999u}, v1::VERTEX_ENCODING_FLOAT32), client::RequestError);
  // The connection goes on after errors.
  EXPECT_TRUE(c.list_rigs().empty());
}

TEST_F(ClientTest, RegisterListFindAndBind) {
  Client c(connect_options("registry"));
  const std::uint32_t id = register_and_bind(c);
  const std::vector<v1::RigInfo> rigs = c.list_rigs();
  ASSERT_EQ(rigs.size(), 1u);
  EXPECT_EQ(rigs[0].rig_id(), id);
  EXPECT_EQ(rigs[0].name(), "target_a");
  EXPECT_EQ(rigs[0].vertex_count(), kVertexCount);
  EXPECT_EQ(rigs[0].source_id(), kSourceId);
  EXPECT_FALSE(rigs[0].is_calibrated());
  ASSERT_TRUE(c.find_rig("target_a"));
  EXPECT_EQ(c.find_rig("target_a")->rig_id(), id);
  ASSERT_TRUE(c.find_rig(std::to_string(id)));
  EXPECT_EQ(c.find_rig(std::to_string(id))->name(), "target_a");
  EXPECT_FALSE(c.find_rig("target_b"));
  EXPECT_FALSE(c.find_rig(std::to_string(id + 1)));
  try {
    c.register_rig("target_a", rig_path_);
    FAIL() << "a second rig of the same name was registered";
  } catch (const client::RequestError& e) {
    EXPECT_EQ(e.status(), v1::STATUS_CODE_ALREADY_EXISTS);
  }
  c.unregister_rig(id);
  EXPECT_TRUE(c.list_rigs().empty());
}

TEST_F(ClientTest, UploadSendsTheRigFileBytes) {
  Client c(connect_options("upload"));
  try {
    const v1::RegisterRigResult r = c.upload_rig("uploaded", rig_path_);
    EXPECT_EQ(r.vertex_count(), kVertexCount);
    ASSERT_TRUE(c.find_rig("uploaded"));
  } catch (const client::RequestError& e) {
    if (e.status() == v1::STATUS_CODE_UNIMPLEMENTED) {
      GTEST_SKIP() << "this daemon does not take uploads yet: " << e.server_message();
    }
    throw;
  }
  EXPECT_THROW(c.upload_rig("nothing", rig_path_.string() + ".absent"), client::ClientError);
}

// Streams small_take over `source`, calibrated on frame 0 given in the request, to a
// subscriber in `encoding`; checks every frame and returns how many arrived.
void stream_and_check(Client& control, client::MarkerSource& source, const Take& take,
                      const v1::StreamDescription& description, std::uint32_t rig_id,
                      v1::VertexEncoding encoding) {
  v1::MarkerFrame frame;
  client::marker_frame(take, 0, description, 0, 0, frame);
  const v1::CalibrateActorResult calibrated = control.calibrate(kSourceId, frame);
  EXPECT_EQ(calibrated.valid_marker_count(), take.marker_count());

  Client subscriber(
      ConnectOptions{control.options().host, control.options().port, "subscriber", 5s, 0, {}});
  subscriber.subscribe(std::array{rig_id}, encoding);
  if (encoding == v1::VERTEX_ENCODING_DELTA_INT16) {
    ASSERT_EQ(subscriber.rest_pose(rig_id).size(), 3 * kVertexCount);
    EXPECT_EQ(subscriber.rest_pose(rig_id)[3 * 7 + 2], test::rest_coordinate(7, 2));
  } else {
    EXPECT_TRUE(subscriber.rest_pose(rig_id).empty());
  }

  ReceivedFrame received;
  std::uint64_t previous_sequence = 0;
  for (std::size_t k = 1; k < take.frame_count(); ++k) {
    const std::uint64_t sent_at = client::realtime_ns();
    client::marker_frame(take, k, description, k, sent_at, frame);
    source.send(frame);
    ASSERT_TRUE(subscriber.receive_frame(received, 5s)) << "frame " << k;
    const v1::VertexFrame& m = received.message;
    EXPECT_EQ(m.rig_id(), rig_id);
    EXPECT_EQ(m.source_sequence(), k);
    EXPECT_EQ(m.capture_time_ns(), sent_at);
    EXPECT_GE(received.decoded_time_ns, sent_at);
    EXPECT_EQ(m.encoding(), encoding);
    EXPECT_EQ(m.timecode().frames(), k % 60);
    if (previous_sequence != 0) {
      EXPECT_EQ(m.sequence(), previous_sequence + 1);
    }
    previous_sequence = m.sequence();
    const std::vector<float> expected = expected_vertices(k);
    if (encoding == v1::VERTEX_ENCODING_FLOAT32) {
      EXPECT_TRUE(same_bits(received.positions, expected)) << "frame " << k;
    } else {
      ASSERT_EQ(received.positions.size(), expected.size());
      float worst = 0.0f;
      for (std::size_t i = 0; i < expected.size(); ++i)
        worst = std::max(
            worst, std::abs(received.positions[i] - expected[i]) - std::abs(expected[i]) * 2.4e-7f);
      EXPECT_LE(worst, m.scale() / 2) << "frame " << k << ", scale " << m.scale();
      EXPECT_GT(m.scale(), 0.0f);
    }
  }
  EXPECT_EQ(source.counters().frames, take.frame_count() - 1);
}

TEST_F(ClientTest, UdpSourceFloat32FramesDecodeBitForBit) {
  Client control(connect_options("control"));
  const std::uint32_t rig = register_and_bind(control);
  const Take take = small_take(20);
  const v1::StreamDescription d = client::stream_description(take, kSourceId, "udp-test");
  client::UdpSource source(udp_options(), d);
  ASSERT_TRUE(eventually([&] { return is_described(kSourceId); }));
  stream_and_check(control, source, take, d, rig, v1::VERTEX_ENCODING_FLOAT32);
  EXPECT_EQ(source.counters().fragmented_frames, 0u);
  EXPECT_EQ(source.counters().datagrams, source.counters().frames + source.counters().descriptions);
  EXPECT_TRUE(eventually([&] { return frames_received(kSourceId) == take.frame_count() - 1; }));
}

TEST_F(ClientTest, TcpSourceDeltaInt16FramesDecodeWithinHalfTheScale) {
  Client control(connect_options("control"));
  const std::uint32_t rig = register_and_bind(control);
  const Take take = small_take(20);
  const v1::StreamDescription d = client::stream_description(take, kSourceId, "tcp-test");
  client::TcpSource source(connect_options("tcp-source"), d);
  ASSERT_TRUE(eventually([&] { return is_described(kSourceId); }));
  stream_and_check(control, source, take, d, rig, v1::VERTEX_ENCODING_DELTA_INT16);
  EXPECT_EQ(source.counters().datagrams, 0u);
  EXPECT_EQ(source.counters().descriptions, 1u);
}

TEST_F(ClientTest, LargeUdpFramesAreFragmentedAndArrive) {
  Client control(connect_options("control"));
  const std::uint32_t rig = register_and_bind(control);
  const Take take = small_take(6, 200);  // 204 markers: 2.4 kB of positions
  const v1::StreamDescription d = client::stream_description(take, kSourceId, "many-markers");
  client::UdpSource source(udp_options(), d);
  ASSERT_TRUE(eventually([&] { return is_described(kSourceId); }));
  stream_and_check(control, source, take, d, rig, v1::VERTEX_ENCODING_FLOAT32);
  EXPECT_EQ(source.counters().fragmented_frames, take.frame_count() - 1);
  EXPECT_GT(source.counters().datagrams, 2 * source.counters().frames);
}

TEST_F(ClientTest, UdpDescriptionIsSentAgainAfterItsInterval) {
  const Take take = small_take(4);
  const v1::StreamDescription d = client::stream_description(take, kSourceId, "repeat");
  client::UdpSourceOptions o = udp_options();
  o.description_interval = 0ns;  // before every frame
  client::UdpSource every(o, d);
  v1::MarkerFrame frame;
  for (std::size_t k = 0; k < take.frame_count(); ++k) {
    client::marker_frame(take, k, d, k + 1, 0, frame);
    every.send(frame);
  }
  EXPECT_EQ(every.counters().descriptions, 1 + take.frame_count());
  o.description_interval = 1h;
  client::UdpSource once(o, d);
  for (std::size_t k = 0; k < take.frame_count(); ++k) once.send(frame);
  EXPECT_EQ(once.counters().descriptions, 1u);
  // Every frame is received; the second source's repeats of the last are duplicates.
  EXPECT_TRUE(eventually([&] { return frames_received(kSourceId) == 2 * take.frame_count(); }));
}

TEST_F(ClientTest, CalibrateOnTheCurrentFrameAndStats) {
  Client control(connect_options("control"));
  const std::uint32_t rig = register_and_bind(control);
  try {
    control.calibrate(kSourceId);
    FAIL() << "calibrating before any frame did not throw";
  } catch (const client::RequestError& e) {
    EXPECT_EQ(e.status(), v1::STATUS_CODE_FAILED_PRECONDITION);
  }
  const Take take = small_take(3);
  const v1::StreamDescription d = client::stream_description(take, kSourceId, "current");
  client::TcpSource source(connect_options("tcp-source"), d);
  v1::MarkerFrame frame;
  client::marker_frame(take, 0, d, 5, 0, frame);
  source.send(frame);
  ASSERT_TRUE(eventually([&] { return frames_received(kSourceId) == 1; }));
  const v1::CalibrateActorResult calibrated = control.calibrate(kSourceId);
  EXPECT_EQ(calibrated.source_sequence(), 5u);
  EXPECT_EQ(calibrated.valid_marker_count(), take.marker_count());
  EXPECT_TRUE(control.find_rig("target_a")->is_calibrated());

  // The subscriber is also the one asking for stats: frames that arrive during the
  // request are kept for receive_frame.
  Client subscriber(connect_options("stats-subscriber"));
  subscriber.subscribe(std::array{rig}, v1::VERTEX_ENCODING_FLOAT32);
  client::marker_frame(take, 1, d, 6, 0, frame);
  source.send(frame);
  ASSERT_TRUE(eventually([&] { return frames_received(kSourceId) == 2; }));
  const v1::GetStatsResult stats = subscriber.stats();
  bool found = false;
  for (const v1::SourceStats& s : stats.sources()) {
    if (s.source_id() != kSourceId) continue;
    found = true;
    EXPECT_EQ(s.frames_received(), 2u);
  }
  EXPECT_TRUE(found);
  ASSERT_EQ(stats.subscribers_size(), 1);
  EXPECT_EQ(stats.subscribers(0).client_name(), "stats-subscriber");
  ReceivedFrame received;
  ASSERT_TRUE(subscriber.receive_frame(received, 5s));
  EXPECT_EQ(received.message.source_sequence(), 6u);
  EXPECT_TRUE(same_bits(received.positions, expected_vertices(1)));
  EXPECT_FALSE(subscriber.receive_frame(received, 50ms));
  subscriber.unsubscribe();
  client::marker_frame(take, 2, d, 7, 0, frame);
  source.send(frame);
  ASSERT_TRUE(eventually([&] { return frames_received(kSourceId) == 3; }));
  EXPECT_FALSE(subscriber.receive_frame(received, 100ms));
}

}  // namespace
}  // namespace facerelay
