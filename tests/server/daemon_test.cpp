// End-to-end tests of facerelayd's server: the real Server in-process on 127.0.0.1 with
// ephemeral ports, plain blocking Boost.Asio clients, the TestRemapStage double as rig.
// Every wait is bounded (poll with a timeout, loops of a few hundred frames at most).

#include <poll.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>
#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/write.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/fragmentation.h"
#include "proto/wire/framing.h"
#include "proto/wire/marker_packing.h"
#include "proto/wire/vertex_encoding.h"
#include "server/daemon.h"
#include "server/options.h"
#include "test_data.h"
#include "tests/eventually.h"
#include "tests/server/test_remap_stage.h"

namespace {

namespace asio = boost::asio;
namespace v1 = facerelay::v1;
namespace wire = facerelay::wire;
using boost::asio::ip::tcp;
using boost::asio::ip::udp;
using facerelay::server::BadInput;
using facerelay::server::Server;
using namespace std::chrono_literals;

constexpr std::uint32_t kSourceId = 7;
constexpr std::size_t kVertexCount = 20000;
// The rig's markers, and the source's: another order, one extra marker.
const std::vector<std::string> kRigMarkers = {"a", "b", "c", "d"};
const std::vector<std::string> kSourceMarkers = {"d", "c", "b", "a", "e"};
constexpr auto kTimeout = 5s;

// A blocking client of the Envelope stream; reads wait at most a timeout (poll).
class Client {
 public:
  Client(asio::io_context& io, std::uint16_t port, int receive_buffer = 0) : socket_(io) {
    socket_.open(tcp::v4());
    if (receive_buffer > 0)
      socket_.set_option(asio::socket_base::receive_buffer_size(receive_buffer));
    socket_.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
  }

  void send(const v1::Envelope& envelope) {
    std::string bytes;
    wire::append_delimited(envelope, bytes);
    asio::write(socket_, asio::buffer(bytes));
  }

  // The next envelope, or nothing when none arrived within `timeout`.
  std::optional<v1::Envelope> receive(std::chrono::milliseconds timeout = kTimeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      const wire::DecodeResult result = decoder_.next();
      if (result.status == wire::DecodeStatus::kMessage) {
        v1::Envelope envelope;
        if (!envelope.ParseFromArray(result.message.data(),
                                     static_cast<int>(result.message.size()))) {
          ADD_FAILURE() << "the server sent a message that is not an Envelope";
          return std::nullopt;
        }
        return envelope;
      }
      if (result.status == wire::DecodeStatus::kFailed) {
        ADD_FAILURE() << decoder_.error();
        return std::nullopt;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left <= 0ms) return std::nullopt;
      pollfd fd{socket_.native_handle(), POLLIN, 0};
      if (::poll(&fd, 1, static_cast<int>(left.count())) <= 0) return std::nullopt;
      boost::system::error_code ec;
      const std::size_t n = socket_.read_some(asio::buffer(buffer_), ec);
      if (ec) return std::nullopt;
      decoder_.append(std::string_view(buffer_.data(), n));
    }
  }

  v1::Welcome hello(const std::string& name) {
    v1::Envelope envelope;
    envelope.mutable_hello()->set_protocol_version(wire::kProtocolVersion);
    envelope.mutable_hello()->set_client_name(name);
    send(envelope);
    const std::optional<v1::Envelope> welcome = receive();
    EXPECT_TRUE(welcome && welcome->has_welcome());
    return welcome && welcome->has_welcome() ? welcome->welcome() : v1::Welcome();
  }

  // Sends `request` and returns its reply (skipping any vertex frames before it).
  tcp::socket& socket() { return socket_; }

  v1::Reply request(v1::Request request) {
    request.set_request_id(++next_request_id_);
    v1::Envelope envelope;
    *envelope.mutable_request() = request;
    send(envelope);
    for (int skipped = 0; skipped < 1000; ++skipped) {
      const std::optional<v1::Envelope> answer = receive();
      if (!answer) break;
      if (answer->has_reply()) {
        EXPECT_EQ(answer->reply().request_id(), request.request_id());
        return answer->reply();
      }
    }
    ADD_FAILURE() << "no reply to request " << request.request_id();
    return v1::Reply();
  }

 private:
  tcp::socket socket_;
  wire::DelimitedDecoder decoder_;
  std::vector<char> buffer_ = std::vector<char>(256 * 1024);
  std::uint64_t next_request_id_ = 0;
};

v1::StreamDescription description(std::uint32_t revision = 1,
                                  v1::LengthUnit unit = v1::LENGTH_UNIT_CENTIMETER) {
  v1::StreamDescription d;
  d.set_source_id(kSourceId);
  d.set_revision(revision);
  d.set_source_name("test-source");
  for (const std::string& name : kSourceMarkers) d.add_marker_names(name);
  d.set_unit(unit);
  d.set_frame_rate_hz(60.0);
  return d;
}

// The neutral position of source marker j: small integers, exact in float.
float neutral_coordinate(std::size_t marker, std::size_t axis) {
  return static_cast<float>(3 * marker + axis) - 4.0f;
}

// The motion of frame k: every marker moves by the same exact vector.
std::array<float, 3> motion(std::uint64_t k) {
  return {static_cast<float>(k), -static_cast<float>(k), 0.5f * static_cast<float>(k)};
}

// A frame with every marker at neutral + motion(k), sequence `sequence`; with `scale`,
// the same frame in another unit (10: in millimetres for a centimetre take).
v1::MarkerFrame frame(std::uint64_t sequence, std::uint64_t k, float scale = 1.0f) {
  const std::array<float, 3> d = motion(k);
  std::vector<float> positions(3 * kSourceMarkers.size());
  for (std::size_t m = 0; m < kSourceMarkers.size(); ++m) {
    for (std::size_t a = 0; a < 3; ++a)
      positions[3 * m + a] = scale * (neutral_coordinate(m, a) + d[a]);
  }
  v1::MarkerFrame f;
  f.set_source_id(kSourceId);
  f.set_description_revision(1);
  f.set_sequence(sequence);
  f.set_capture_time_ns(1000 + sequence);
  wire::pack_markers(positions, f);
  return f;
}

// What the double gives for frame k after calibration on frame k = 0, bit for bit.
std::vector<float> expected_vertices(std::uint64_t k, std::size_t vertex_count = kVertexCount) {
  const std::array<float, 3> d = motion(k);
  std::vector<float> v(3 * vertex_count);
  for (std::size_t i = 0; i < vertex_count; ++i) {
    for (std::size_t a = 0; a < 3; ++a)
      v[3 * i + a] = facerelay::test::rest_coordinate(i, a) + d[a];
  }
  return v;
}

std::vector<float> decoded_vertices(const v1::VertexFrame& f) {
  std::vector<float> v(3 * f.vertex_count());
  wire::decode_float32({reinterpret_cast<const std::byte*>(f.payload().data()), f.payload().size()},
                       v);
  return v;
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

using facerelay::test::eventually;

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    spdlog::set_level(spdlog::level::warn);
    rig_path_ =
        facerelay::test::scratch_dir("facerelay_daemon_test") / "facerelay_server_test_rig.txt";
    std::ofstream rig(rig_path_);
    rig << "vertices " << kVertexCount << "\nmarkers";
    for (const std::string& m : kRigMarkers) rig << ' ' << m;
    rig << '\n';
    rig.close();

    facerelay::server::ServerOptions options = facerelay::server::ServerOptions::defaults();
    options.marker_filter =
        facerelay::server::MarkerFilter::none;  // exact values (ingest_test: the filter)
    options.bind_address = "127.0.0.1";
    options.udp_port = 0;
    options.tcp_port = 0;
    options.metrics_port = 0;
    options.worker_threads = 2;
    options.subscriber_queue_depth = 8;
    options.rig_directory = rig_path_.parent_path();
    server_ = std::make_unique<Server>(options, facerelay::test::load_test_rig);
    ASSERT_NE(server_->tcp_port(), 0);
    ASSERT_NE(server_->udp_port(), 0);
    stopped_ = std::async(std::launch::async, [s = server_.get()] { s->run(); });
    udp_.open(udp::v4());
    udp_target_ = udp::endpoint(asio::ip::make_address("127.0.0.1"), server_->udp_port());
  }

  void TearDown() override {
    server_->stop();
    if (stopped_.wait_for(10s) != std::future_status::ready) {
      ADD_FAILURE() << "the server did not stop within 10 s";
      (void)server_.release();  // still running: leak it rather than destroy it under its threads
      std::abort();
    }
    stopped_.get();
    server_.reset();
    std::filesystem::remove(rig_path_);
  }

  void send_udp(const std::string& bytes) { udp_.send_to(asio::buffer(bytes), udp_target_); }

  void send_udp(const v1::MarkerFrame& f) {
    v1::Datagram d;
    *d.mutable_marker_frame() = f;
    send_udp(d.SerializeAsString());
  }

  void send_udp(const v1::StreamDescription& description) {
    v1::Datagram d;
    *d.mutable_stream_description() = description;
    send_udp(d.SerializeAsString());
  }

  std::uint64_t frames_received() {
    const v1::GetStatsResult stats = server_->stats();
    for (const v1::SourceStats& s : stats.sources()) {
      if (s.source_id() == kSourceId) return s.frames_received();
    }
    return 0;
  }

  // Registers the test rig, binds the source, describes it and calibrates on frame 0.
  std::uint32_t set_up_rig(Client& control) {
    v1::Request request;
    request.mutable_register_rig()->set_name("target_a");
    request.mutable_register_rig()->set_rig_path(rig_path_.string());
    const v1::Reply registered = control.request(request);
    EXPECT_EQ(registered.status(), v1::STATUS_CODE_OK) << registered.message();
    EXPECT_EQ(registered.register_rig().vertex_count(), kVertexCount);
    const std::uint32_t rig_id = registered.register_rig().rig_id();

    request.Clear();
    request.mutable_bind_source()->set_source_id(kSourceId);
    request.mutable_bind_source()->add_rig_ids(rig_id);
    const v1::Reply bound = control.request(request);
    EXPECT_EQ(bound.status(), v1::STATUS_CODE_OK) << bound.message();

    send_udp(description());
    send_udp(frame(1, 0));
    EXPECT_TRUE(eventually([&] { return frames_received() >= 1; }));

    request.Clear();
    request.mutable_calibrate_actor()->set_source_id(kSourceId);
    request.mutable_calibrate_actor()->mutable_current_frame();
    const v1::Reply calibrated = control.request(request);
    EXPECT_EQ(calibrated.status(), v1::STATUS_CODE_OK) << calibrated.message();
    EXPECT_EQ(calibrated.calibrate_actor().source_sequence(), 1u);
    EXPECT_EQ(calibrated.calibrate_actor().valid_marker_count(), kSourceMarkers.size());
    return rig_id;
  }

  v1::Reply subscribe(Client& client, std::uint32_t rig_id, v1::VertexEncoding encoding) {
    v1::Request request;
    request.mutable_subscribe()->add_rig_ids(rig_id);
    request.mutable_subscribe()->set_encoding(encoding);
    return client.request(request);
  }

  std::filesystem::path rig_path_;
  std::unique_ptr<Server> server_;
  std::future<void> stopped_;
  asio::io_context io_;
  udp::socket udp_{io_};
  udp::endpoint udp_target_;
};

TEST_F(ServerTest, HelloIsWelcomedAndPortsAreEphemeral) {
  Client client(io_, server_->tcp_port());
  const v1::Welcome welcome = client.hello("test-client");
  EXPECT_EQ(welcome.protocol_version(), wire::kProtocolVersion);
  EXPECT_EQ(welcome.server_name(), "facerelayd");
  EXPECT_GT(welcome.max_message_size(), 0u);
}

TEST_F(ServerTest, RequestBeforeHelloIsRefusedAndTheStreamGoesOn) {
  Client client(io_, server_->tcp_port());
  v1::Request request;
  request.mutable_list_rigs();
  EXPECT_EQ(client.request(request).status(), v1::STATUS_CODE_FAILED_PRECONDITION);
  client.hello("late-hello");
  const v1::Reply listed = client.request(request);
  EXPECT_EQ(listed.status(), v1::STATUS_CODE_OK);
  EXPECT_EQ(listed.list_rigs().rigs_size(), 0);
}

TEST_F(ServerTest, FramesReachEverySubscriberInOrderAndAStalledOneOnlyLosesItsOwn) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const std::uint32_t rig_id = set_up_rig(control);

  Client reader(io_, server_->tcp_port());
  reader.hello("reader");
  const v1::Reply subscribed = subscribe(reader, rig_id, v1::VERTEX_ENCODING_FLOAT32);
  ASSERT_EQ(subscribed.status(), v1::STATUS_CODE_OK) << subscribed.message();

  // Never reads after its reply, with a small receive window: its queue must overflow.
  Client stalled(io_, server_->tcp_port(), 4096);
  stalled.hello("stalled");
  const v1::Reply stalled_subscribed = subscribe(stalled, rig_id, v1::VERTEX_ENCODING_DELTA_INT16);
  ASSERT_EQ(stalled_subscribed.status(), v1::STATUS_CODE_OK) << stalled_subscribed.message();
  ASSERT_EQ(stalled_subscribed.subscribe().rest_poses_size(), 1);
  EXPECT_EQ(stalled_subscribed.subscribe().rest_poses(0).vertex_count(), kVertexCount);

  // Frames k = 1 .. N alternate between UDP and TCP ingest; each is awaited by the reader
  // before the next is sent, so the reader never falls behind.
  constexpr std::uint64_t kFrames = 150;
  std::uint64_t first_sequence = 0;
  for (std::uint64_t k = 1; k <= kFrames; ++k) {
    const v1::MarkerFrame f = frame(k + 1, k);
    if (k % 2 == 0) {
      send_udp(f);
    } else {
      v1::Envelope envelope;
      *envelope.mutable_marker_frame() = f;
      control.send(envelope);
    }
    const std::optional<v1::Envelope> received = reader.receive();
    ASSERT_TRUE(received && received->has_vertex_frame()) << "frame " << k << " did not arrive";
    const v1::VertexFrame& vf = received->vertex_frame();
    EXPECT_EQ(vf.rig_id(), rig_id);
    EXPECT_EQ(vf.source_sequence(), k + 1);
    EXPECT_EQ(vf.capture_time_ns(), 1000 + k + 1);
    if (k == 1) first_sequence = vf.sequence();
    EXPECT_EQ(vf.sequence(), first_sequence + k - 1) << "a gap before frame " << k;
    EXPECT_EQ(vf.encoding(), v1::VERTEX_ENCODING_FLOAT32);
    ASSERT_EQ(vf.vertex_count(), kVertexCount);
    EXPECT_TRUE(same_bits(decoded_vertices(vf), expected_vertices(k))) << "frame " << k;
  }

  // A frame counts as sent when its write completes, which may be just after the reader
  // has it: wait for the reader's count before looking at the stats.
  const auto reader_frames_sent = [&] {
    const v1::GetStatsResult now = server_->stats();
    for (const v1::SubscriberStats& s : now.subscribers()) {
      if (s.client_name() == "reader") return s.frames_sent();
    }
    return std::uint64_t{0};
  };
  EXPECT_TRUE(eventually([&] { return reader_frames_sent() == kFrames; }));
  const v1::GetStatsResult stats = server_->stats();
  ASSERT_EQ(stats.subscribers_size(), 2);
  for (const v1::SubscriberStats& s : stats.subscribers()) {
    if (s.client_name() == "reader") {
      EXPECT_EQ(s.frames_dropped(), 0u);
      EXPECT_EQ(s.frames_sent(), kFrames);
    } else {
      EXPECT_EQ(s.client_name(), "stalled");
      std::cout << "stalled subscriber: " << s.frames_sent() << " frames sent, "
                << s.frames_dropped() << " dropped of " << kFrames << "\n";
      EXPECT_GT(s.frames_dropped(), 0u);
      EXPECT_LT(s.frames_sent(), kFrames);
    }
    EXPECT_EQ(s.queue_depth(), 8u);
  }
  ASSERT_EQ(stats.rigs_size(), 1);
  // The frame before calibration is not applied: the actor had no neutral yet.
  EXPECT_EQ(stats.rigs(0).frames_applied(), kFrames);
  EXPECT_EQ(server_->bad_input_count(BadInput::kUncalibrated), 1u);
}

TEST_F(ServerTest, DeltaInt16SubscriberDecodesWithinTheScale) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const std::uint32_t rig_id = set_up_rig(control);
  Client reader(io_, server_->tcp_port());
  reader.hello("delta-reader");
  const v1::Reply subscribed = subscribe(reader, rig_id, v1::VERTEX_ENCODING_DELTA_INT16);
  ASSERT_EQ(subscribed.status(), v1::STATUS_CODE_OK) << subscribed.message();
  const std::string& rest_bytes = subscribed.subscribe().rest_poses(0).positions();
  std::vector<float> rest(3 * kVertexCount);
  wire::decode_float32({reinterpret_cast<const std::byte*>(rest_bytes.data()), rest_bytes.size()},
                       rest);
  EXPECT_TRUE(same_bits(rest, expected_vertices(0)));

  send_udp(frame(2, 3));
  const std::optional<v1::Envelope> received = reader.receive();
  ASSERT_TRUE(received && received->has_vertex_frame());
  const v1::VertexFrame& vf = received->vertex_frame();
  ASSERT_EQ(vf.encoding(), v1::VERTEX_ENCODING_DELTA_INT16);
  std::vector<float> decoded(3 * kVertexCount);
  wire::decode_delta_int16(
      {reinterpret_cast<const std::byte*>(vf.payload().data()), vf.payload().size()}, vf.scale(),
      rest, decoded);
  const std::vector<float> expected = expected_vertices(3);
  float worst = 0.0f;
  for (std::size_t i = 0; i < decoded.size(); ++i)
    worst = std::max(worst, std::abs(decoded[i] - expected[i]));
  // Half a step plus the float32 rounding of a sum below 2^14.
  EXPECT_LE(worst, vf.scale() / 2 + 0.001f);
  EXPECT_GT(vf.scale(), 0.0f);
}

TEST_F(ServerTest, BadInputIsCountedAnsweredAndTheStreamGoesOn) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const std::uint32_t rig_id = set_up_rig(control);
  Client reader(io_, server_->tcp_port());
  reader.hello("reader");
  ASSERT_EQ(subscribe(reader, rig_id, v1::VERTEX_ENCODING_FLOAT32).status(), v1::STATUS_CODE_OK);

  // Not a Datagram (a field 1 length running past the end).
  send_udp(std::string("\x0a\x7f garbage", 10));
  EXPECT_TRUE(
      eventually([&] { return server_->bad_input_count(BadInput::kMalformedDatagram) == 1; }));

  v1::MarkerFrame wrong_count = frame(2, 1);
  wrong_count.set_marker_count(4);
  send_udp(wrong_count);
  EXPECT_TRUE(
      eventually([&] { return server_->bad_input_count(BadInput::kWrongMarkerCount) == 1; }));

  v1::MarkerFrame undescribed = frame(2, 1);
  undescribed.set_source_id(99);
  send_udp(undescribed);
  EXPECT_TRUE(
      eventually([&] { return server_->bad_input_count(BadInput::kUndescribedSource) == 1; }));

  v1::MarkerFrame old_revision = frame(2, 1);
  old_revision.set_description_revision(5);
  send_udp(old_revision);
  EXPECT_TRUE(
      eventually([&] { return server_->bad_input_count(BadInput::kUnknownRevision) == 1; }));

  // A TCP message that is not an Envelope: counted, the connection stays usable.
  const std::string garbage("\x03\x0a\x7f\x00", 4);  // length 3, then a truncated field 1
  boost::asio::write(control.socket(), boost::asio::buffer(garbage));
  EXPECT_TRUE(
      eventually([&] { return server_->bad_input_count(BadInput::kMalformedEnvelope) == 1; }));

  // Unknown rigs: every request is answered, the connection stays usable.
  v1::Request request;
  request.mutable_subscribe()->add_rig_ids(999);
  const v1::Reply unknown_subscribe = reader.request(request);
  EXPECT_EQ(unknown_subscribe.status(), v1::STATUS_CODE_NOT_FOUND);
  EXPECT_NE(unknown_subscribe.message().find("999"), std::string::npos)
      << unknown_subscribe.message();
  request.Clear();
  request.mutable_unregister_rig()->set_rig_id(999);
  EXPECT_EQ(control.request(request).status(), v1::STATUS_CODE_NOT_FOUND);
  request.Clear();
  request.mutable_bind_source()->set_source_id(kSourceId);
  request.mutable_bind_source()->add_rig_ids(999);
  EXPECT_EQ(control.request(request).status(), v1::STATUS_CODE_NOT_FOUND);
  request.Clear();
  request.mutable_register_rig()->set_name("missing");
  request.mutable_register_rig()->set_rig_path("no/such/rig.txt");
  const v1::Reply missing = control.request(request);
  EXPECT_EQ(missing.status(), v1::STATUS_CODE_NOT_FOUND);
  EXPECT_NE(missing.message().find("no/such/rig.txt"), std::string::npos) << missing.message();
  request.Clear();
  request.mutable_register_rig()->set_name("target_a");
  request.mutable_register_rig()->set_rig_path(rig_path_.string());
  EXPECT_EQ(control.request(request).status(), v1::STATUS_CODE_ALREADY_EXISTS);

  // A NaN on rig marker "a" (source marker 3): counted, the marker is left out, and since
  // every marker moves alike the frame is still exact.
  v1::MarkerFrame with_nan = frame(2, 4);
  std::string& positions = *with_nan.mutable_positions();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(positions.data() + (3 * 3 + 1) * sizeof(float), &nan, sizeof(float));
  send_udp(with_nan);
  std::optional<v1::Envelope> received = reader.receive();
  ASSERT_TRUE(received && received->has_vertex_frame());
  EXPECT_EQ(received->vertex_frame().source_sequence(), 2u);
  EXPECT_TRUE(same_bits(decoded_vertices(received->vertex_frame()), expected_vertices(4)));
  EXPECT_EQ(server_->bad_input_count(BadInput::kNanPositions), 1u);

  // The stream goes on, and a stale frame (sequence 2 again) is dropped.
  send_udp(frame(2, 5));
  send_udp(frame(3, 6));
  received = reader.receive();
  ASSERT_TRUE(received && received->has_vertex_frame());
  EXPECT_EQ(received->vertex_frame().source_sequence(), 3u);
  EXPECT_TRUE(same_bits(decoded_vertices(received->vertex_frame()), expected_vertices(6)));
  EXPECT_EQ(server_->bad_input_count(BadInput::kStaleFrame), 1u);
  EXPECT_EQ(server_->bad_input_count(BadInput::kMalformedDatagram), 1u);

  request.Clear();
  request.mutable_get_stats();
  const v1::Reply stats = control.request(request);
  ASSERT_EQ(stats.status(), v1::STATUS_CODE_OK);
  bool has_unattributed = false;
  for (const v1::SourceStats& s : stats.get_stats().sources()) {
    if (s.source_id() == 0) {
      has_unattributed = true;
      EXPECT_EQ(s.datagrams_malformed(), 1u);
    }
    if (s.source_id() == kSourceId) {
      EXPECT_EQ(s.frames_duplicate(), 1u);
    }
  }
  EXPECT_TRUE(has_unattributed);
}

TEST_F(ServerTest, UnregisteredRigStopsItsFramesAndListingFollows) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const std::uint32_t rig_id = set_up_rig(control);
  v1::Request request;
  request.mutable_list_rigs();
  v1::Reply listed = control.request(request);
  ASSERT_EQ(listed.list_rigs().rigs_size(), 1);
  EXPECT_EQ(listed.list_rigs().rigs(0).name(), "target_a");
  EXPECT_EQ(listed.list_rigs().rigs(0).source_id(), kSourceId);
  EXPECT_TRUE(listed.list_rigs().rigs(0).is_calibrated());

  request.Clear();
  request.mutable_unregister_rig()->set_rig_id(rig_id);
  EXPECT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
  request.Clear();
  request.mutable_list_rigs();
  listed = control.request(request);
  EXPECT_EQ(listed.list_rigs().rigs_size(), 0);
}

TEST_F(ServerTest, FragmentedFramesAreReassembledAndDecimationSkipsFrames) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const std::uint32_t rig_id = set_up_rig(control);
  Client every(io_, server_->tcp_port());
  every.hello("every");
  ASSERT_EQ(subscribe(every, rig_id, v1::VERTEX_ENCODING_FLOAT32).status(), v1::STATUS_CODE_OK);
  Client second(io_, server_->tcp_port());
  second.hello("every-second");
  v1::Request request;
  request.mutable_subscribe()->add_rig_ids(rig_id);
  request.mutable_subscribe()->set_encoding(v1::VERTEX_ENCODING_FLOAT32);
  request.mutable_subscribe()->set_decimation(2);
  ASSERT_EQ(second.request(request).status(), v1::STATUS_CODE_OK);

  constexpr std::uint64_t kFrames = 6;
  std::vector<std::uint64_t> every_sequences;
  for (std::uint64_t k = 1; k <= kFrames; ++k) {
    v1::Datagram datagram;
    *datagram.mutable_marker_frame() = frame(k + 1, k);
    wire::SplitOptions split;
    split.max_datagram_size = 64;
    std::vector<std::string> pieces = wire::split_datagram(datagram.SerializeAsString(), kSourceId,
                                                           static_cast<std::uint32_t>(k), split);
    ASSERT_GT(pieces.size(), 2u);
    for (auto it = pieces.rbegin(); it != pieces.rend(); ++it) send_udp(*it);  // last first
    const std::optional<v1::Envelope> received = every.receive();
    ASSERT_TRUE(received && received->has_vertex_frame()) << "frame " << k;
    EXPECT_EQ(received->vertex_frame().source_sequence(), k + 1);
    EXPECT_TRUE(same_bits(decoded_vertices(received->vertex_frame()), expected_vertices(k)));
    every_sequences.push_back(received->vertex_frame().sequence());
  }
  // The decimated subscriber gets the frames whose rig sequence is a multiple of 2.
  for (std::uint64_t sequence : every_sequences) {
    if (sequence % 2 != 0) continue;
    const std::optional<v1::Envelope> received = second.receive();
    ASSERT_TRUE(received && received->has_vertex_frame());
    EXPECT_EQ(received->vertex_frame().sequence(), sequence);
  }
  EXPECT_FALSE(second.receive(std::chrono::milliseconds(200)).has_value());
}

TEST_F(ServerTest, TwoRigsOnOneSourceEachKeepTheirOrder) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const std::uint32_t rig_a = set_up_rig(control);
  v1::Request request;
  request.mutable_register_rig()->set_name("target_b");
  request.mutable_register_rig()->set_rig_path(rig_path_.string());
  const v1::Reply registered = control.request(request);
  ASSERT_EQ(registered.status(), v1::STATUS_CODE_OK) << registered.message();
  const std::uint32_t rig_b = registered.register_rig().rig_id();
  EXPECT_NE(rig_a, rig_b);
  request.Clear();
  request.mutable_bind_source()->set_source_id(kSourceId);
  request.mutable_bind_source()->add_rig_ids(rig_a);
  request.mutable_bind_source()->add_rig_ids(rig_b);
  ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
  request.Clear();
  request.mutable_calibrate_actor()->set_source_id(kSourceId);
  request.mutable_calibrate_actor()->mutable_current_frame();
  const v1::Reply calibrated = control.request(request);
  ASSERT_EQ(calibrated.status(), v1::STATUS_CODE_OK) << calibrated.message();

  Client reader(io_, server_->tcp_port());
  reader.hello("reader");
  request.Clear();
  request.mutable_subscribe()->add_rig_ids(rig_a);
  request.mutable_subscribe()->add_rig_ids(rig_b);
  ASSERT_EQ(reader.request(request).status(), v1::STATUS_CODE_OK);

  // Frames of the two rigs interleave in any order; each rig's come in order.
  constexpr std::uint64_t kFrames = 40;
  std::map<std::uint32_t, std::uint64_t> next_k = {{rig_a, 1}, {rig_b, 1}};
  for (std::uint64_t k = 1; k <= kFrames; ++k) {
    send_udp(frame(k + 1, k));
    for (int rig = 0; rig < 2; ++rig) {
      const std::optional<v1::Envelope> received = reader.receive();
      ASSERT_TRUE(received && received->has_vertex_frame()) << "frame " << k;
      const v1::VertexFrame& vf = received->vertex_frame();
      ASSERT_EQ(next_k.count(vf.rig_id()), 1u);
      const std::uint64_t expected_k = next_k[vf.rig_id()]++;
      EXPECT_EQ(vf.source_sequence(), expected_k + 1) << "rig " << vf.rig_id();
      EXPECT_TRUE(same_bits(decoded_vertices(vf), expected_vertices(expected_k)));
    }
  }
  EXPECT_EQ(next_k[rig_a], kFrames + 1);
  EXPECT_EQ(next_k[rig_b], kFrames + 1);
}

TEST_F(ServerTest, ARigThatThrowsIsCountedAndTheOthersGoOn) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const std::uint32_t good = set_up_rig(control);
  const std::filesystem::path throwing_path =
      facerelay::test::scratch_dir("facerelay_daemon_test") /
      "facerelay_server_test_throwing_rig.txt";
  std::ofstream(throwing_path) << "vertices 10\nmarkers a b\nthrow_on_apply 1\n";
  v1::Request request;
  request.mutable_register_rig()->set_name("throwing");
  request.mutable_register_rig()->set_rig_path(throwing_path.string());
  const v1::Reply registered = control.request(request);
  ASSERT_EQ(registered.status(), v1::STATUS_CODE_OK) << registered.message();
  request.Clear();
  request.mutable_bind_source()->set_source_id(kSourceId);
  request.mutable_bind_source()->add_rig_ids(registered.register_rig().rig_id());
  ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);

  Client reader(io_, server_->tcp_port());
  reader.hello("reader");
  ASSERT_EQ(subscribe(reader, good, v1::VERTEX_ENCODING_FLOAT32).status(), v1::STATUS_CODE_OK);
  for (std::uint64_t k = 1; k <= 3; ++k) {
    send_udp(frame(k + 1, k));
    const std::optional<v1::Envelope> received = reader.receive();
    ASSERT_TRUE(received && received->has_vertex_frame()) << "frame " << k;
    EXPECT_TRUE(same_bits(decoded_vertices(received->vertex_frame()), expected_vertices(k)));
  }
  EXPECT_TRUE(eventually([&] { return server_->bad_input_count(BadInput::kApplyFailed) == 3; }));
  std::filesystem::remove(throwing_path);
}

// Within float rounding of `expected` (relative to each coordinate, plus an absolute floor).
bool is_close(const std::vector<float>& actual, const std::vector<float>& expected,
              double tolerance = 1e-5) {
  if (actual.size() != expected.size()) return false;
  for (std::size_t i = 0; i < actual.size(); ++i) {
    if (std::abs(double{actual[i]} - expected[i]) > tolerance * (1.0 + std::abs(expected[i]))) {
      return false;
    }
  }
  return true;
}

// Registers a test rig from `text` under `name`; returns its id.
std::uint32_t register_rig(Client& control, const std::string& name,
                           const std::filesystem::path& path, const std::string& text) {
  std::ofstream(path) << text;
  v1::Request request;
  request.mutable_register_rig()->set_name(name);
  request.mutable_register_rig()->set_rig_path(path.string());
  const v1::Reply reply = control.request(request);
  EXPECT_EQ(reply.status(), v1::STATUS_CODE_OK) << reply.message();
  return reply.register_rig().rig_id();
}

v1::Reply bind(Client& control, std::uint32_t rig_id) {
  v1::Request request;
  request.mutable_bind_source()->set_source_id(kSourceId);
  request.mutable_bind_source()->add_rig_ids(rig_id);
  return control.request(request);
}

v1::Reply calibrate_current(Client& control) {
  v1::Request request;
  request.mutable_calibrate_actor()->set_source_id(kSourceId);
  request.mutable_calibrate_actor()->mutable_current_frame();
  return control.request(request);
}

std::optional<v1::RigInfo> rig_info(Client& control, std::uint32_t rig_id) {
  v1::Request request;
  request.mutable_list_rigs();
  const v1::Reply reply = control.request(request);
  for (const v1::RigInfo& info : reply.list_rigs().rigs()) {
    if (info.rig_id() == rig_id) return info;
  }
  return std::nullopt;
}

// The same take in millimetres (values x10, unit millimetres) drives a centimetre rig
// exactly like the centimetre take; a millimetre rig gets the motions x10.
TEST_F(ServerTest, EverySourceIsConvertedIntoEachRigsUnit) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const auto dir = facerelay::test::scratch_dir("facerelay_daemon_test");
  const std::uint32_t cm_rig = register_rig(control, "cm_rig", dir / "units_cm_rig.txt",
                                            "vertices 100\nmarkers a b c d\nunits cm\n");
  const std::uint32_t mm_rig = register_rig(control, "mm_rig", dir / "units_mm_rig.txt",
                                            "vertices 100\nmarkers a b c d\nunits mm\n");
  ASSERT_EQ(rig_info(control, cm_rig)->unit(), v1::LENGTH_UNIT_CENTIMETER);
  ASSERT_EQ(rig_info(control, mm_rig)->unit(), v1::LENGTH_UNIT_MILLIMETER);
  v1::Request request;
  request.mutable_bind_source()->set_source_id(kSourceId);
  request.mutable_bind_source()->add_rig_ids(cm_rig);
  request.mutable_bind_source()->add_rig_ids(mm_rig);
  ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
  send_udp(description(1, v1::LENGTH_UNIT_MILLIMETER));
  send_udp(frame(1, 0, 10.0f));
  ASSERT_TRUE(eventually([&] { return frames_received() >= 1; }));
  ASSERT_EQ(calibrate_current(control).status(), v1::STATUS_CODE_OK);

  Client reader(io_, server_->tcp_port());
  reader.hello("reader");
  ASSERT_EQ(subscribe(reader, cm_rig, v1::VERTEX_ENCODING_FLOAT32).status(), v1::STATUS_CODE_OK);
  ASSERT_EQ(subscribe(reader, mm_rig, v1::VERTEX_ENCODING_FLOAT32).status(), v1::STATUS_CODE_OK);
  for (std::uint64_t k = 1; k <= 5; ++k) {
    send_udp(frame(k + 1, k, 10.0f));
    for (int n = 0; n < 2; ++n) {
      const std::optional<v1::Envelope> received = reader.receive();
      ASSERT_TRUE(received && received->has_vertex_frame()) << "frame " << k;
      const v1::VertexFrame& f = received->vertex_frame();
      std::vector<float> expected(3 * 100);
      const std::array<float, 3> d = motion(k);
      const float rig_scale = f.rig_id() == mm_rig ? 10.0f : 1.0f;
      for (std::size_t i = 0; i < 100; ++i) {
        for (std::size_t a = 0; a < 3; ++a) {
          expected[3 * i + a] = facerelay::test::rest_coordinate(i, a) + rig_scale * d[a];
        }
      }
      EXPECT_TRUE(is_close(decoded_vertices(f), expected))
          << "rig " << f.rig_id() << " frame " << k;
    }
  }
}

// A subscriber of more rigs than the queue depth gets every rig's frame: the queue's
// depth is per rig, and the frames of one marker frame arrive in one burst.
TEST_F(ServerTest, ASubscriberOfManyRigsLosesNoFrameOfTheSameInstant) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const auto dir = facerelay::test::scratch_dir("facerelay_daemon_test");
  constexpr int kRigs = 24;  // three times the queue depth of 8
  v1::Request request;
  request.mutable_bind_source()->set_source_id(kSourceId);
  for (int r = 0; r < kRigs; ++r) {
    const std::string name = "many_" + std::to_string(r);
    request.mutable_bind_source()->add_rig_ids(
        register_rig(control, name, dir / (name + ".txt"), "vertices 100\nmarkers a b c d\n"));
  }
  ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
  send_udp(description());
  send_udp(frame(1, 0));
  ASSERT_TRUE(eventually([&] { return frames_received() >= 1; }));
  ASSERT_EQ(calibrate_current(control).status(), v1::STATUS_CODE_OK);

  Client reader(io_, server_->tcp_port());
  reader.hello("many-reader");
  v1::Request subscribe_all;
  *subscribe_all.mutable_subscribe()->mutable_rig_ids() = request.bind_source().rig_ids();
  subscribe_all.mutable_subscribe()->set_encoding(v1::VERTEX_ENCODING_FLOAT32);
  ASSERT_EQ(reader.request(subscribe_all).status(), v1::STATUS_CODE_OK);
  constexpr std::uint64_t kFrames = 10;
  std::map<std::uint32_t, std::uint64_t> received;
  for (std::uint64_t k = 1; k <= kFrames; ++k) {
    send_udp(frame(k + 1, k));
    for (int r = 0; r < kRigs; ++r) {
      const std::optional<v1::Envelope> envelope = reader.receive();
      ASSERT_TRUE(envelope && envelope->has_vertex_frame()) << "frame " << k << ", " << r;
      ++received[envelope->vertex_frame().rig_id()];
    }
  }
  EXPECT_EQ(received.size(), static_cast<std::size_t>(kRigs));
  for (const auto& [rig_id, count] : received) EXPECT_EQ(count, kFrames) << "rig " << rig_id;
  EXPECT_EQ(server_->bad_input_count(BadInput::kStaleFrame), 0u);
  const v1::GetStatsResult stats = server_->stats();
  for (const v1::SubscriberStats& s : stats.subscribers()) {
    if (s.client_name() == "many-reader") {
      EXPECT_EQ(s.frames_dropped(), 0u);
    }
  }
}

TEST_F(ServerTest, ADescriptionWithoutAUnitIsRefusedAndCounted) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  send_udp(description(1, v1::LENGTH_UNIT_UNSPECIFIED));
  send_udp(frame(1, 0));
  send_udp(frame(2, 1));
  ASSERT_TRUE(eventually(
      [&] { return server_->bad_input_count(BadInput::kUnspecifiedUnit) == 3; }));  // 1 + 2 frames
  EXPECT_EQ(frames_received(), 0u);
  const v1::Reply reply = calibrate_current(control);
  EXPECT_EQ(reply.status(), v1::STATUS_CODE_FAILED_PRECONDITION);
  EXPECT_NE(reply.message().find("no frame"), std::string::npos) << reply.message();
}

// Calibrating needs no bound rig; rigs bound later, rebound or registered again use the
// actor's neutral.
TEST_F(ServerTest, CalibrationBelongsToTheActor) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  send_udp(description());
  send_udp(frame(1, 0));
  ASSERT_TRUE(eventually([&] { return frames_received() >= 1; }));
  const v1::Reply calibrated = calibrate_current(control);
  ASSERT_EQ(calibrated.status(), v1::STATUS_CODE_OK) << calibrated.message();
  EXPECT_NE(calibrated.message().find("no rig is bound yet"), std::string::npos);

  const auto dir = facerelay::test::scratch_dir("facerelay_daemon_test");
  const std::string text = "vertices 100\nmarkers a b c d\n";
  std::uint32_t rig = register_rig(control, "late", dir / "late_rig.txt", text);
  EXPECT_FALSE(rig_info(control, rig)->is_calibrated());
  const v1::Reply bound = bind(control, rig);
  ASSERT_EQ(bound.status(), v1::STATUS_CODE_OK) << bound.message();
  EXPECT_NE(bound.message().find("calibrated on its actor's neutral"), std::string::npos);
  EXPECT_TRUE(rig_info(control, rig)->is_calibrated());

  Client reader(io_, server_->tcp_port());
  reader.hello("reader");
  std::uint64_t sequence = 1;
  const auto expect_frame = [&](std::uint32_t rig_id) {
    ASSERT_EQ(subscribe(reader, rig_id, v1::VERTEX_ENCODING_FLOAT32).status(), v1::STATUS_CODE_OK);
    send_udp(frame(++sequence, 4));
    const std::optional<v1::Envelope> received = reader.receive();
    ASSERT_TRUE(received && received->has_vertex_frame());
    EXPECT_EQ(received->vertex_frame().rig_id(), rig_id);
    EXPECT_TRUE(same_bits(decoded_vertices(received->vertex_frame()), expected_vertices(4, 100)));
  };
  expect_frame(rig);

  // Unregistered and registered again under the same name: bound, it is calibrated.
  v1::Request request;
  request.mutable_unregister_rig()->set_rig_id(rig);
  ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
  rig = register_rig(control, "late", dir / "late_rig.txt", text);
  ASSERT_EQ(bind(control, rig).status(), v1::STATUS_CODE_OK);
  EXPECT_TRUE(rig_info(control, rig)->is_calibrated());
  expect_frame(rig);

  // Bound to a source whose actor has no neutral, the rig is not calibrated and its
  // frames are counted, not applied with another actor's neutral.
  request.Clear();
  request.mutable_bind_source()->set_source_id(kSourceId + 1);
  request.mutable_bind_source()->add_rig_ids(rig);
  const v1::Reply rebound = control.request(request);
  ASSERT_EQ(rebound.status(), v1::STATUS_CODE_OK);
  EXPECT_NE(rebound.message().find("not calibrated yet"), std::string::npos) << rebound.message();
  ASSERT_TRUE(eventually([&] { return !rig_info(control, rig)->is_calibrated(); }));
}

TEST_F(ServerTest, CalibrationRepliesNameTheCause) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  v1::Request request;
  request.mutable_calibrate_actor()->set_source_id(kSourceId);
  *request.mutable_calibrate_actor()->mutable_frame() = frame(1, 0);
  v1::Reply reply = control.request(request);
  EXPECT_EQ(reply.status(), v1::STATUS_CODE_FAILED_PRECONDITION);
  EXPECT_NE(reply.message().find("no StreamDescription"), std::string::npos) << reply.message();

  send_udp(description(2));
  ASSERT_TRUE(eventually([&] {
    v1::MarkerFrame probe = frame(1, 0);
    probe.set_description_revision(2);
    v1::Request r;
    r.mutable_calibrate_actor()->set_source_id(kSourceId);
    *r.mutable_calibrate_actor()->mutable_frame() = probe;
    return control.request(r).status() == v1::STATUS_CODE_OK;
  }));
  reply = control.request(request);  // names revision 1
  EXPECT_EQ(reply.status(), v1::STATUS_CODE_INVALID_ARGUMENT);
  EXPECT_NE(reply.message().find("revision 1"), std::string::npos) << reply.message();
  EXPECT_NE(reply.message().find("revision 2"), std::string::npos) << reply.message();

  v1::MarkerFrame short_frame = frame(1, 0);
  short_frame.set_description_revision(2);
  short_frame.set_marker_count(3);
  *request.mutable_calibrate_actor()->mutable_frame() = short_frame;
  reply = control.request(request);
  EXPECT_EQ(reply.status(), v1::STATUS_CODE_INVALID_ARGUMENT);
  EXPECT_NE(reply.message().find("3 markers"), std::string::npos) << reply.message();
}

TEST_F(ServerTest, AHelloOfAnotherProtocolVersionIsRefused) {
  for (const std::uint32_t version : {0u, 2u}) {
    Client client(io_, server_->tcp_port());
    v1::Envelope hello;
    hello.mutable_hello()->set_protocol_version(version);
    hello.mutable_hello()->set_client_name("future-client");
    client.send(hello);
    const std::optional<v1::Envelope> answer = client.receive();
    ASSERT_TRUE(answer && answer->has_reply()) << "version " << version;
    EXPECT_EQ(answer->reply().status(), v1::STATUS_CODE_UNIMPLEMENTED);
    EXPECT_NE(answer->reply().message().find("version " + std::to_string(version)),
              std::string::npos)
        << answer->reply().message();
    // Then the daemon closes the connection.
    boost::system::error_code ec;
    std::array<char, 16> byte;
    pollfd fd{client.socket().native_handle(), POLLIN, 0};
    ASSERT_EQ(::poll(&fd, 1, 5000), 1);
    EXPECT_EQ(client.socket().read_some(asio::buffer(byte), ec), 0u);
    EXPECT_EQ(ec, asio::error::eof);
  }
  EXPECT_EQ(server_->bad_input_count(BadInput::kUnsupportedProtocol), 2u);
}

TEST_F(ServerTest, ASubscriptionWithoutAnEncodingGetsFloat32AndRepliesSayTheUnit) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  v1::Request request;
  request.mutable_register_rig()->set_name("target_a");
  request.mutable_register_rig()->set_rig_path(rig_path_.string());
  const v1::Reply registered = control.request(request);
  ASSERT_EQ(registered.status(), v1::STATUS_CODE_OK);
  EXPECT_EQ(registered.register_rig().unit(), v1::LENGTH_UNIT_CENTIMETER);
  const std::uint32_t rig_id = registered.register_rig().rig_id();
  ASSERT_EQ(bind(control, rig_id).status(), v1::STATUS_CODE_OK);
  send_udp(description());
  send_udp(frame(1, 0));
  ASSERT_TRUE(eventually([&] { return frames_received() >= 1; }));
  ASSERT_EQ(calibrate_current(control).status(), v1::STATUS_CODE_OK);
  Client reader(io_, server_->tcp_port());
  reader.hello("reader");
  ASSERT_EQ(subscribe(reader, rig_id, v1::VERTEX_ENCODING_UNSPECIFIED).status(),
            v1::STATUS_CODE_OK);
  send_udp(frame(2, 1));
  const std::optional<v1::Envelope> received = reader.receive();
  ASSERT_TRUE(received && received->has_vertex_frame());
  EXPECT_EQ(received->vertex_frame().encoding(), v1::VERTEX_ENCODING_FLOAT32);
  EXPECT_TRUE(same_bits(decoded_vertices(received->vertex_frame()), expected_vertices(1)));
}

// One HTTP exchange with the metrics endpoint: sends `request` verbatim, reads to EOF.
std::string http_exchange(asio::io_context& io, std::uint16_t port, const std::string& request) {
  tcp::socket socket(io);
  socket.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
  asio::write(socket, asio::buffer(request));
  std::string response;
  std::array<char, 16 * 1024> buffer;
  for (;;) {
    pollfd fd{socket.native_handle(), POLLIN, 0};
    if (::poll(&fd, 1, 5000) <= 0) break;
    boost::system::error_code ec;
    const std::size_t n = socket.read_some(asio::buffer(buffer), ec);
    response.append(buffer.data(), n);
    if (ec) break;
  }
  return response;
}

std::string http_get(asio::io_context& io, std::uint16_t port, const std::string& target) {
  return http_exchange(
      io, port, "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n");
}

// The samples of a text exposition, `name{labels}` -> value; fails on a malformed line.
std::map<std::string, double> parse_exposition(const std::string& response) {
  std::map<std::string, double> samples;
  const std::size_t body = response.find("\r\n\r\n");
  EXPECT_NE(body, std::string::npos);
  std::istringstream lines(response.substr(body + 4));
  std::set<std::string> typed;
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("# HELP ", 0) == 0) continue;
    if (line.rfind("# TYPE ", 0) == 0) {
      std::istringstream fields(line.substr(7));
      std::string name, type;
      fields >> name >> type;
      EXPECT_TRUE(type == "counter" || type == "gauge" || type == "histogram") << line;
      if (type == "counter") {
        EXPECT_TRUE(name.ends_with("_total")) << line;
      }
      EXPECT_TRUE(typed.insert(name).second) << "family typed twice: " << line;
      continue;
    }
    const std::size_t space = line.rfind(' ');
    EXPECT_NE(space, std::string::npos) << line;
    if (space == std::string::npos) continue;
    const std::string key = line.substr(0, space);
    EXPECT_EQ(key.rfind("facerelay_", 0), 0u) << line;
    samples[key] = std::stod(line.substr(space + 1));
  }
  return samples;
}

TEST_F(ServerTest, MetricsCountWhatWasSentAndServeOnlyMetrics) {
  Client control(io_, server_->tcp_port());
  control.hello("control");
  const std::uint32_t rig_id = set_up_rig(control);
  Client reader(io_, server_->tcp_port());
  reader.hello("metrics-reader");
  ASSERT_EQ(subscribe(reader, rig_id, v1::VERTEX_ENCODING_FLOAT32).status(), v1::STATUS_CODE_OK);
  constexpr std::uint64_t kFrames = 40;
  for (std::uint64_t k = 1; k <= kFrames; ++k) {
    send_udp(frame(k + 1, k));
    const std::optional<v1::Envelope> received = reader.receive();
    ASSERT_TRUE(received && received->has_vertex_frame()) << "frame " << k;
  }
  v1::MarkerFrame wrong = frame(500, 1);
  wrong.set_marker_count(3);
  send_udp(wrong);
  send_udp(frame(2, 1));  // stale: older than one already applied
  send_udp(std::string("\xff\xff not a datagram"));
  ASSERT_TRUE(eventually([&] { return server_->bad_input_count(BadInput::kStaleFrame) == 1; }));

  const std::string rig = "rig_id=\"" + std::to_string(rig_id) + "\",rig=\"target_a\"";
  std::map<std::string, double> samples;
  std::string reader_labels;
  // A frame's sent count is taken when its write completes, just after the reader has it.
  ASSERT_TRUE(eventually([&] {
    const std::string response = http_get(io_, server_->metrics_port(), "/metrics");
    EXPECT_EQ(response.rfind("HTTP/1.1 200", 0), 0u) << response.substr(0, 200);
    EXPECT_NE(response.find("text/plain; version=0.0.4"), std::string::npos);
    samples = parse_exposition(response);
    for (const auto& [key, value] : samples) {
      if (key.starts_with("facerelay_subscriber_frames_sent_total{") &&
          key.find("client=\"metrics-reader\"") != std::string::npos) {
        reader_labels = key.substr(key.find('{'));
      }
    }
    return !reader_labels.empty() &&
           samples["facerelay_subscriber_frames_sent_total" + reader_labels] == kFrames;
  }));
  // The calibration frame, the N frames and the stale one were received; the stale one
  // and the wrong-count one are dropped before any rig.
  EXPECT_EQ(samples["facerelay_marker_frames_received_total{source_id=\"7\"}"], kFrames + 2);
  // The calibration frame came before the actor's neutral: dropped as uncalibrated.
  EXPECT_EQ(samples["facerelay_vertex_frames_total{" + rig + "}"], kFrames);
  EXPECT_EQ(samples["facerelay_drops_total{reason=\"uncalibrated\"}"], 1);
  EXPECT_EQ(samples["facerelay_subscriber_frames_dropped_total" + reader_labels], 0);
  EXPECT_EQ(samples["facerelay_subscriber_queue_frames" + reader_labels], 0);
  for (std::size_t i = 0; i < static_cast<std::size_t>(BadInput::kCount); ++i) {
    const auto reason = static_cast<BadInput>(i);
    const std::string key = "facerelay_drops_total{reason=\"" +
                            std::string(facerelay::server::bad_input_name(reason)) + "\"}";
    ASSERT_EQ(samples.count(key), 1u) << key;
    EXPECT_EQ(samples[key], static_cast<double>(server_->bad_input_count(reason))) << key;
  }
  EXPECT_EQ(samples["facerelay_drops_total{reason=\"wrong_marker_count\"}"], 1);
  EXPECT_EQ(samples["facerelay_drops_total{reason=\"stale_frame\"}"], 1);
  EXPECT_EQ(samples["facerelay_drops_total{reason=\"malformed_datagram\"}"], 1);
  EXPECT_EQ(samples.count("facerelay_drops_total{reason=\"subscriber_queue\"}"), 1u);
  EXPECT_GT(samples["facerelay_uptime_seconds"], 0);
  // Histograms: cumulative buckets ending in +Inf == _count; apply and queue count every
  // applied frame, encode every one with a subscriber, write every frame sent.
  const std::map<std::string, double> expected_counts = {
      {"queue", kFrames}, {"apply", kFrames}, {"encode", kFrames}, {"write", kFrames}};
  for (const auto& [stage, count] : expected_counts) {
    const std::string prefix =
        "facerelay_stage_latency_seconds_bucket{stage=\"" + stage + "\",le=\"";
    double previous = 0;
    std::size_t buckets = 0;
    for (const auto& [key, value] : samples) {
      if (key.rfind(prefix, 0) != 0) continue;
      ++buckets;
      if (key.ends_with("le=\"+Inf\"}")) continue;  // map order is by text, not by bound
      EXPECT_LE(value, samples[prefix + "+Inf\"}"]) << key;
      previous = std::max(previous, value);
    }
    EXPECT_EQ(buckets, facerelay::server::LatencyHistogram::kBoundsSeconds.size() + 1) << stage;
    const std::string labels = "{stage=\"" + stage + "\"}";
    EXPECT_EQ(samples["facerelay_stage_latency_seconds_count" + labels], count) << stage;
    EXPECT_EQ(samples[prefix + "+Inf\"}"], count) << stage;
    EXPECT_GT(samples["facerelay_stage_latency_seconds_sum" + labels], 0) << stage;
  }

  EXPECT_EQ(http_get(io_, server_->metrics_port(), "/other").rfind("HTTP/1.1 404", 0), 0u);
  EXPECT_EQ(http_exchange(io_, server_->metrics_port(), "NOT HTTP AT ALL\r\n\r\n")
                .rfind("HTTP/1.1 400", 0),
            0u);
  EXPECT_EQ(http_exchange(io_, server_->metrics_port(),
                          "POST /metrics HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n"
                          "Connection: close\r\n\r\n")
                .rfind("HTTP/1.1 405", 0),
            0u);
}

TEST(LatencyHistogram, BucketsAreCumulativeWithSumAndCount) {
  facerelay::server::LatencyHistogram h;
  h.observe(3us);   // <= 5 us
  h.observe(5us);   // <= 5 us (bounds are inclusive)
  h.observe(7us);   // <= 10 us
  h.observe(2s);    // +Inf only
  h.observe(-1us);  // counted as 0
  std::string text;
  h.write(text, "x", "a=\"b\"");
  EXPECT_NE(text.find("x_bucket{a=\"b\",le=\"5e-06\"} 3\n"), std::string::npos) << text;
  EXPECT_NE(text.find("x_bucket{a=\"b\",le=\"1e-05\"} 4\n"), std::string::npos) << text;
  EXPECT_NE(text.find("x_bucket{a=\"b\",le=\"0.1\"} 4\n"), std::string::npos) << text;
  EXPECT_NE(text.find("x_bucket{a=\"b\",le=\"+Inf\"} 5\n"), std::string::npos) << text;
  EXPECT_NE(text.find("x_sum{a=\"b\"} 2.000015\n"), std::string::npos) << text;
  EXPECT_NE(text.find("x_count{a=\"b\"} 5\n"), std::string::npos) << text;
  EXPECT_EQ(facerelay::server::MetricsText::label("l", "a\"b\\c\nd"), "l=\"a\\\"b\\\\c\\nd\"");
}

TEST_F(ServerTest, StopsWithAClientStillConnected) {
  Client client(io_, server_->tcp_port());
  client.hello("lingering");
  server_->stop();
  ASSERT_EQ(stopped_.wait_for(10s), std::future_status::ready);
  // The server closed the connection: the client reads end-of-stream, not a timeout.
  EXPECT_FALSE(client.receive(2s).has_value());
}

}  // namespace

namespace {

TEST(Server, StopBeforeRunReturnsAtOnce) {
  facerelay::server::ServerOptions options = facerelay::server::ServerOptions::defaults();
  options.marker_filter =
      facerelay::server::MarkerFilter::none;  // exact values (ingest_test: the filter)
  options.udp_port = 0;
  options.tcp_port = 0;
  options.metrics_port = 0;
  options.worker_threads = 2;
  Server server(options, facerelay::test::load_test_rig);
  server.stop();
  std::future<void> stopped = std::async(std::launch::async, [&] { server.run(); });
  ASSERT_EQ(stopped.wait_for(10s), std::future_status::ready);
  stopped.get();
}

}  // namespace

// ---------------------------------------------------------------------------------------
// The registry in a state directory: two Server instances in sequence on one directory.

namespace {

// The double's rig file text for `vertex_count` vertices driven by kRigMarkers.
std::string test_rig_text(std::size_t vertex_count) {
  std::string text = "vertices " + std::to_string(vertex_count) + "\nmarkers";
  for (const std::string& m : kRigMarkers) text += " " + m;
  return text + "\n";
}

// A Server running on its own thread, stopped (bounded) when destroyed.
class RunningServer {
 public:
  explicit RunningServer(const std::filesystem::path& state_directory) {
    facerelay::server::ServerOptions options = facerelay::server::ServerOptions::defaults();
    options.marker_filter =
        facerelay::server::MarkerFilter::none;  // exact values (ingest_test: the filter)
    options.udp_port = 0;
    options.tcp_port = 0;
    options.metrics_port = 0;
    options.worker_threads = 2;
    options.state_directory = state_directory;
    options.rig_directory = facerelay::test::scratch_dir("facerelay_daemon_test");
    server_ = std::make_unique<Server>(options, facerelay::test::load_test_rig);
    stopped_ = std::async(std::launch::async, [s = server_.get()] { s->run(); });
  }
  ~RunningServer() {
    server_->stop();
    if (stopped_.wait_for(10s) != std::future_status::ready) {
      ADD_FAILURE() << "the server did not stop within 10 s";
      std::abort();
    }
  }
  Server& operator*() { return *server_; }
  Server* operator->() { return server_.get(); }

 private:
  std::unique_ptr<Server> server_;
  std::future<void> stopped_;
};

class PersistenceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    spdlog::set_level(spdlog::level::off);
    const std::string test = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    state_ = facerelay::test::scratch_dir("facerelay_daemon_test") / ("facerelay_state_" + test);
    rig_path_ =
        facerelay::test::scratch_dir("facerelay_daemon_test") / ("facerelay_rig_" + test + ".txt");
    std::filesystem::remove_all(state_);
    std::ofstream(rig_path_) << test_rig_text(kVertexCount);
    udp_.open(udp::v4());
  }
  void TearDown() override {
    std::filesystem::remove_all(state_);
    std::filesystem::remove(rig_path_);
  }

  void send_udp(Server& server, const google::protobuf::Message& content) {
    v1::Datagram d;
    if (const auto* f = dynamic_cast<const v1::MarkerFrame*>(&content)) {
      *d.mutable_marker_frame() = *f;
    } else {
      *d.mutable_stream_description() = dynamic_cast<const v1::StreamDescription&>(content);
    }
    const std::string bytes = d.SerializeAsString();
    udp_.send_to(asio::buffer(bytes),
                 udp::endpoint(asio::ip::make_address("127.0.0.1"), server.udp_port()));
  }

  static std::uint64_t frames_received(const Server& server) {
    const v1::GetStatsResult stats = server.stats();
    for (const v1::SourceStats& s : stats.sources()) {
      if (s.source_id() == kSourceId) return s.frames_received();
    }
    return 0;
  }

  static v1::Reply register_path(Client& client, const std::string& name,
                                 const std::filesystem::path& path) {
    v1::Request request;
    request.mutable_register_rig()->set_name(name);
    request.mutable_register_rig()->set_rig_path(path.string());
    return client.request(request);
  }

  static v1::Reply register_upload(Client& client, const std::string& name,
                                   const std::string& bytes) {
    v1::Request request;
    request.mutable_register_rig()->set_name(name);
    request.mutable_register_rig()->mutable_upload()->set_rig_file(bytes);
    return client.request(request);
  }

  static v1::ListRigsResult list(Client& client) {
    v1::Request request;
    request.mutable_list_rigs();
    return client.request(request).list_rigs();
  }

  // Registers target_a from the path and target_b (500 vertices) uploaded, binds both
  // to the source and calibrates them on frame k = 0. Returns their ids.
  std::pair<std::uint32_t, std::uint32_t> set_up_two_rigs(Server& server, Client& control) {
    const v1::Reply a = register_path(control, "target_a", rig_path_);
    EXPECT_EQ(a.status(), v1::STATUS_CODE_OK) << a.message();
    const v1::Reply b = register_upload(control, "target_b", test_rig_text(500));
    EXPECT_EQ(b.status(), v1::STATUS_CODE_OK) << b.message();
    EXPECT_EQ(b.register_rig().vertex_count(), 500u);
    v1::Request request;
    request.mutable_bind_source()->set_source_id(kSourceId);
    request.mutable_bind_source()->add_rig_ids(a.register_rig().rig_id());
    request.mutable_bind_source()->add_rig_ids(b.register_rig().rig_id());
    EXPECT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
    send_udp(server, description());
    send_udp(server, frame(1, 0));
    EXPECT_TRUE(eventually([&] { return frames_received(server) >= 1; }));
    request.Clear();
    request.mutable_calibrate_actor()->set_source_id(kSourceId);
    request.mutable_calibrate_actor()->mutable_current_frame();
    const v1::Reply calibrated = control.request(request);
    EXPECT_EQ(calibrated.status(), v1::STATUS_CODE_OK) << calibrated.message();
    return {a.register_rig().rig_id(), b.register_rig().rig_id()};
  }

  // Subscribes a new client to `rig_id`, streams frame k = 3 and checks its vertices.
  void expect_streams(Server& server, std::uint32_t rig_id, std::size_t vertex_count) {
    Client subscriber(io_, server.tcp_port());
    subscriber.hello("subscriber");
    v1::Request request;
    request.mutable_subscribe()->add_rig_ids(rig_id);
    request.mutable_subscribe()->set_encoding(v1::VERTEX_ENCODING_FLOAT32);
    ASSERT_EQ(subscriber.request(request).status(), v1::STATUS_CODE_OK);
    send_udp(server, description());
    static std::uint64_t sequence = 100;
    send_udp(server, frame(++sequence, 3));
    const std::optional<v1::Envelope> received = subscriber.receive();
    ASSERT_TRUE(received && received->has_vertex_frame());
    EXPECT_EQ(received->vertex_frame().rig_id(), rig_id);
    EXPECT_TRUE(
        same_bits(decoded_vertices(received->vertex_frame()), expected_vertices(3, vertex_count)));
  }

  std::filesystem::path state_;
  std::filesystem::path rig_path_;
  asio::io_context io_;
  udp::socket udp_{io_};
};

TEST_F(PersistenceTest, RegistryAndCalibrationsSurviveARestart) {
  std::uint32_t id_a = 0;
  std::uint32_t id_b = 0;
  v1::ListRigsResult before;
  {
    RunningServer server(state_);
    Client control(io_, server->tcp_port());
    control.hello("control");
    std::tie(id_a, id_b) = set_up_two_rigs(*server, control);
    before = list(control);
    ASSERT_EQ(before.rigs_size(), 2);
    EXPECT_TRUE(before.rigs(0).is_calibrated());
    EXPECT_TRUE(before.rigs(1).is_calibrated());
  }
  // The registry keeps its own copy: the original rig file is not needed any more.
  std::filesystem::remove(rig_path_);
  RunningServer server(state_);
  Client control(io_, server->tcp_port());
  control.hello("control");
  const v1::ListRigsResult after = list(control);
  ASSERT_EQ(after.rigs_size(), 2);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(after.rigs(i).rig_id(), before.rigs(i).rig_id());
    EXPECT_EQ(after.rigs(i).name(), before.rigs(i).name());
    EXPECT_EQ(after.rigs(i).vertex_count(), before.rigs(i).vertex_count());
    EXPECT_EQ(after.rigs(i).source_id(), kSourceId);
    EXPECT_TRUE(after.rigs(i).is_calibrated());
  }
  // Calibrated on the saved neutral: frame k = 3 moves every vertex by motion(3).
  expect_streams(*server, id_a, kVertexCount);
  expect_streams(*server, id_b, 500);
  // Ids are never reused: the next rig gets a new one.
  const v1::Reply c = register_upload(control, "target_c", test_rig_text(10));
  ASSERT_EQ(c.status(), v1::STATUS_CODE_OK) << c.message();
  EXPECT_GT(c.register_rig().rig_id(), std::max(id_a, id_b));
}

TEST_F(PersistenceTest, TheActorsNeutralSurvivesARestartForRigsRegisteredAfterIt) {
  {
    RunningServer server(state_);
    Client control(io_, server->tcp_port());
    control.hello("control");
    send_udp(*server, description());
    send_udp(*server, frame(1, 0));
    ASSERT_TRUE(eventually([&] { return frames_received(*server) >= 1; }));
    v1::Request request;
    request.mutable_calibrate_actor()->set_source_id(kSourceId);
    request.mutable_calibrate_actor()->mutable_current_frame();
    ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);  // no rig at all
  }
  RunningServer server(state_);
  Client control(io_, server->tcp_port());
  control.hello("control");
  const v1::Reply registered = register_path(control, "target_a", rig_path_);
  ASSERT_EQ(registered.status(), v1::STATUS_CODE_OK) << registered.message();
  v1::Request request;
  request.mutable_bind_source()->set_source_id(kSourceId);
  request.mutable_bind_source()->add_rig_ids(registered.register_rig().rig_id());
  ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
  EXPECT_TRUE(list(control).rigs(0).is_calibrated());
  expect_streams(*server, registered.register_rig().rig_id(), kVertexCount);
}

TEST_F(PersistenceTest, ACorruptFileIsSkippedAndTheRestLoads) {
  std::uint32_t id_a = 0;
  std::uint32_t id_b = 0;
  {
    RunningServer server(state_);
    Client control(io_, server->tcp_port());
    control.hello("control");
    std::tie(id_a, id_b) = set_up_two_rigs(*server, control);
  }
  const std::filesystem::path record = state_ / "rigs" / (std::to_string(id_a) + ".record");
  ASSERT_TRUE(std::filesystem::exists(record));
  std::filesystem::resize_file(record, std::filesystem::file_size(record) - 2);
  RunningServer server(state_);
  Client control(io_, server->tcp_port());
  control.hello("control");
  const v1::ListRigsResult after = list(control);
  ASSERT_EQ(after.rigs_size(), 1);
  EXPECT_EQ(after.rigs(0).rig_id(), id_b);
  EXPECT_TRUE(after.rigs(0).is_calibrated());
  expect_streams(*server, id_b, 500);
}

TEST_F(PersistenceTest, UnregisteredRigIsGoneAfterARestart) {
  std::uint32_t id_a = 0;
  {
    RunningServer server(state_);
    Client control(io_, server->tcp_port());
    control.hello("control");
    id_a = set_up_two_rigs(*server, control).first;
    v1::Request request;
    request.mutable_unregister_rig()->set_rig_id(id_a);
    ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
  }
  RunningServer server(state_);
  Client control(io_, server->tcp_port());
  control.hello("control");
  const v1::ListRigsResult after = list(control);
  ASSERT_EQ(after.rigs_size(), 1);
  EXPECT_NE(after.rigs(0).rig_id(), id_a);
  EXPECT_FALSE(std::filesystem::exists(state_ / "rigs" / (std::to_string(id_a) + ".rig")));
}

TEST_F(PersistenceTest, CorruptUploadIsAnInvalidArgumentWithOrWithoutAStateDirectory) {
  for (const std::filesystem::path& state : {state_, std::filesystem::path()}) {
    RunningServer server(state);
    Client control(io_, server->tcp_port());
    control.hello("control");
    const v1::Reply corrupt = register_upload(control, "broken", "FRRG\x01 not a rig");
    EXPECT_EQ(corrupt.status(), v1::STATUS_CODE_INVALID_ARGUMENT) << corrupt.message();
    EXPECT_NE(corrupt.message().find("not a valid rig"), std::string::npos) << corrupt.message();
    EXPECT_EQ(register_upload(control, "empty", "").status(), v1::STATUS_CODE_INVALID_ARGUMENT);
    EXPECT_EQ(list(control).rigs_size(), 0);
    // A valid upload registers and streams without a state directory too.
    const v1::Reply good = register_upload(control, "uploaded", test_rig_text(64));
    ASSERT_EQ(good.status(), v1::STATUS_CODE_OK) << good.message();
    v1::Request request;
    request.mutable_bind_source()->set_source_id(kSourceId);
    request.mutable_bind_source()->add_rig_ids(good.register_rig().rig_id());
    ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
    send_udp(*server, description());
    const std::uint64_t before = frames_received(*server);
    send_udp(*server, frame(1, 0));
    ASSERT_TRUE(eventually([&] { return frames_received(*server) > before; }));
    request.Clear();
    request.mutable_calibrate_actor()->set_source_id(kSourceId);
    request.mutable_calibrate_actor()->mutable_current_frame();
    ASSERT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
    expect_streams(*server, good.register_rig().rig_id(), 64);
    if (!state.empty()) {
      std::size_t rig_files = 0;
      for (const auto& entry : std::filesystem::directory_iterator(state / "rigs"))
        rig_files += entry.path().extension() == ".rig";
      EXPECT_EQ(rig_files, 1u);  // the broken upload left nothing behind
    }
  }
}

}  // namespace
