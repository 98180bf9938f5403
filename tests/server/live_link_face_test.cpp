// The Live Link Face port (server/live_link_face_listener.h) of the real daemon on
// loopback: a bundled CSV take sent as the app's datagrams becomes marker frames of the
// kit's actor (checked against core's CurveMarkers and the offline synth()), bad
// datagrams are counted by reason beside a good stream, a silent device goes stale and
// comes back, and devices past the limit wait for a stale slot.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "core/curve_drive.h"
#include "core/curve_markers.h"
#include "core/face_kit.h"
#include "core/face_model.h"
#include "core/live_link_csv.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "core/rig_file.h"
#include "proto/wire/live_link_face_packet.h"
#include "proto/wire/marker_packing.h"
#include "proto/wire/vertex_encoding.h"
#include "server/core_remap_stage.h"
#include "server/options.h"
#include "tests/server/daemon_fixture.h"

namespace facerelay::test {
namespace {

using namespace fixture;
using server::BadInput;

constexpr std::uint32_t kFirstSource = 1000;

std::vector<std::string> curve_names() {
  std::vector<std::string> names;
  for (const auto name : wire::live_link_face_curve_names()) names.emplace_back(name);
  return names;
}

/// Row f of a take as the app's datagram (curves matched by name).
wire::LiveLinkFacePacket packet_of_row(const Take& take, std::size_t f, const std::string& device,
                                       const std::string& subject) {
  wire::LiveLinkFacePacket p;
  p.device_id = device;
  p.subject_name = subject;
  const Timecode& tc = *take.timecodes[f];
  p.frame_number = ((tc.hours * 60 + tc.minutes) * 60 + tc.seconds) * tc.base_rate + tc.frames;
  p.subframe = static_cast<float>(tc.subframe);
  p.rate_numerator = tc.base_rate;
  p.has_curves = take.frame_valid[f] != 0;
  const auto& names = wire::live_link_face_curve_names();
  for (std::size_t i = 0; i < names.size(); ++i) {
    const int c = take.channel_index(std::string(names[i]));
    p.curves[i] =
        p.has_curves ? static_cast<float>(take.channel(f, static_cast<std::size_t>(c))) : 0.0f;
  }
  return p;
}

/// The value of `series` (`name{labels}`) in a metrics text, or -1 when absent.
double metric(const std::string& text, const std::string& series) {
  const std::size_t at = text.find("\n" + series + " ");
  if (at == std::string::npos) return -1.0;
  return std::stod(text.substr(at + series.size() + 2));
}

class LiveLinkFaceTest : public DaemonFixture {
 protected:
  void configure(server::ServerOptions& options) override {
    options.live_link_face_port = 0;
    options.face_kit_directory = ict_kit();
    options.live_link_face_timeout = timeout_;
    options.live_link_face_max_devices = max_devices_;
  }
  std::string scratch_name() const override { return "facerelay_live_link_face_test"; }

  void send_llf(const wire::LiveLinkFacePacket& p) {
    std::string bytes;
    wire::encode_live_link_face(p, bytes);
    send_llf_bytes(bytes);
  }
  void send_llf_bytes(const std::string& bytes) {
    udp_.send_to(asio::buffer(bytes), udp::endpoint(asio::ip::make_address("127.0.0.1"),
                                                    server_->live_link_face_port()));
  }
  std::uint64_t frames_of(std::uint32_t source_id) {
    const v1::GetStatsResult stats = server_->stats();
    for (const v1::SourceStats& s : stats.sources()) {
      if (s.source_id() == source_id) return s.frames_received();
    }
    return 0;
  }
  std::vector<server::LiveLinkFaceDevice> devices() { return server_->live_link_face()->devices(); }

  std::chrono::milliseconds timeout_{60000};
  std::size_t max_devices_ = 8;
};

TEST_F(LiveLinkFaceTest, ATakesRowsBecomeMarkerFramesOfTheKitsActor) {
  const Take take = read_live_link_csv(data_path("takes/arkit/S88-001.csv"));
  // The first 100 rows and the next 60 lost-tracking rows (S88-001 loses tracking in
  // places): both kinds of datagram.
  std::vector<std::size_t> rows;
  std::size_t lost_rows = 0;
  for (std::size_t f = 0; f < take.frame_count() && rows.size() < 160; ++f) {
    if (rows.size() < 100 || take.frame_valid[f] == 0) rows.push_back(f);
  }
  for (const std::size_t f : rows) lost_rows += take.frame_valid[f] == 0;
  ASSERT_GT(lost_rows, 0u);

  TcpClient viewer(io_, server_->tcp_port());
  ASSERT_TRUE(viewer.hello("viewer"));
  v1::Request subscribe;
  subscribe.mutable_subscribe()->add_marker_source_ids(kFirstSource);
  ASSERT_EQ(viewer.request(subscribe).status(), v1::STATUS_CODE_OK);

  std::vector<wire::LiveLinkFacePacket> sent;
  for (const std::size_t f : rows) {
    sent.push_back(packet_of_row(take, f, "device-1", "S88"));
    send_llf(sent.back());
    const std::uint64_t k = sent.size();
    ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource) == k; })) << "row " << f;
  }

  // The offline path of the same rows: the kit's markers of the (float) curves, and
  // synth() of the take with head motion from the take.
  const FaceModel model(ict_kit());
  const MarkerLayout layout = read_marker_layout(ict_kit() / "markers/ict39.json");
  const Vertices actor = read_obj_vertices(ict_kit() / "identities/actor.obj");
  const CurveMarkers kit(model, layout, actor, curve_names(), HeadMotion::Take);
  SynthOptions options;
  options.head_motion = HeadMotion::Take;
  const SynthResult offline = synth(model, layout, actor, take, options);

  const std::optional<v1::Envelope> first = viewer.receive();
  ASSERT_TRUE(first && first->has_stream_description());
  const v1::StreamDescription& d = first->stream_description();
  EXPECT_EQ(d.source_id(), kFirstSource);
  EXPECT_EQ(d.source_name(), "S88");
  EXPECT_EQ(d.unit(), v1::LENGTH_UNIT_CENTIMETER);
  ASSERT_EQ(static_cast<std::size_t>(d.marker_names_size()), layout.markers.size());
  for (std::size_t m = 0; m < layout.markers.size(); ++m)
    EXPECT_EQ(d.marker_names(static_cast<int>(m)), layout.markers[m].name);

  const std::size_t M = layout.markers.size();
  std::vector<double> curves(wire::kLiveLinkFaceCurveCount);
  std::vector<double> weights;
  Vertices expected;
  std::vector<float> positions(3 * M);
  std::vector<std::uint8_t> valid(M);
  double largest_offline_cm = 0.0;
  for (std::size_t i = 0; i < sent.size(); ++i) {
    const std::optional<v1::Envelope> got = viewer.receive();
    ASSERT_TRUE(got && got->has_marker_frame()) << i;
    const v1::MarkerFrame& frame = got->marker_frame();
    EXPECT_EQ(frame.sequence(), i + 1);
    EXPECT_GT(frame.capture_time_ns(), 0u);
    const Timecode& tc = *take.timecodes[rows[i]];
    EXPECT_EQ(frame.timecode().hours(), static_cast<std::uint32_t>(tc.hours));
    EXPECT_EQ(frame.timecode().seconds(), static_cast<std::uint32_t>(tc.seconds));
    EXPECT_EQ(frame.timecode().frames(), static_cast<std::uint32_t>(tc.frames));
    EXPECT_EQ(frame.timecode().frame_rate(), 60u);
    EXPECT_EQ(frame.timecode().subframe(),
              static_cast<std::uint32_t>(std::round(static_cast<float>(tc.subframe) * 1000.0)))
        << i;
    ASSERT_EQ(wire::unpack_markers(frame, positions, valid), wire::UnpackStatus::kOk);
    if (!sent[i].has_curves) {
      for (const auto v : valid) EXPECT_EQ(v, 0) << "a header-only datagram: tracking lost";
      EXPECT_EQ(offline.markers.frame_valid[rows[i]], 0);
      continue;
    }
    std::copy(sent[i].curves.begin(), sent[i].curves.end(), curves.begin());
    ASSERT_TRUE(kit.frame(curves, weights, expected));
    for (std::size_t m = 0; m < M; ++m) {
      ASSERT_EQ(valid[m], 1);
      for (int a = 0; a < 3; ++a) {
        EXPECT_EQ(positions[3 * m + a],
                  static_cast<float>(expected(static_cast<Eigen::Index>(m), a)));
        const double off = offline.markers.positions[rows[i] * M + m][a];
        largest_offline_cm = std::max(largest_offline_cm, std::abs(positions[3 * m + a] - off));
      }
    }
  }
  // The datagram carries float curves, the CSV's doubles: within float precision of a
  // face of ~20 cm.
  EXPECT_LT(largest_offline_cm, 1e-4);
  const auto now = devices();
  ASSERT_EQ(now.size(), 1u);
  EXPECT_EQ(now[0].frames, sent.size());
  EXPECT_EQ(now[0].lost_frames, lost_rows);
  EXPECT_FALSE(now[0].is_stale);
}

TEST_F(LiveLinkFaceTest, BadDatagramsAreCountedByReasonBesideAGoodStream) {
  const Take take = read_live_link_csv(data_path("takes/arkit/facial.csv"));
  std::string good;
  wire::encode_live_link_face(packet_of_row(take, 0, "device-1", "facial"), good);
  std::string wrong_version = good;
  wrong_version[0] = 5;
  const std::size_t count_at = good.size() - 1 - 4 * wire::kLiveLinkFaceCurveCount;
  std::string wrong_count = good;
  wrong_count[count_at] = 52;
  wire::LiveLinkFacePacket nan = packet_of_row(take, 0, "device-1", "facial");
  nan.curves[17] = std::nanf("");
  std::string nan_bytes;
  wire::encode_live_link_face(nan, nan_bytes);
  const std::vector<std::pair<std::string, BadInput>> bad = {
      {"", BadInput::kLiveLinkFaceShort},
      {good.substr(0, 20), BadInput::kLiveLinkFaceShort},
      {good.substr(0, good.size() - 3), BadInput::kLiveLinkFaceTruncated},
      {good + std::string(600, 'x'), BadInput::kLiveLinkFaceTruncated},
      {wrong_version, BadInput::kLiveLinkFaceWrongVersion},
      {wrong_count, BadInput::kLiveLinkFaceWrongCount},
      {nan_bytes, BadInput::kLiveLinkFaceNonFinite},
  };
  std::uint64_t good_sent = 0;
  for (int round = 0; round < 3; ++round) {
    for (const auto& [bytes, reason] : bad) send_llf_bytes(bytes);
    for (std::size_t f = 1; f <= 10; ++f) {
      send_llf(packet_of_row(take, static_cast<std::size_t>(round) * 10 + f, "device-1", "facial"));
      ++good_sent;
      ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource) == good_sent; }));
    }
  }
  for (const BadInput reason :
       {BadInput::kLiveLinkFaceShort, BadInput::kLiveLinkFaceTruncated,
        BadInput::kLiveLinkFaceWrongVersion, BadInput::kLiveLinkFaceWrongCount,
        BadInput::kLiveLinkFaceNonFinite}) {
    std::uint64_t expected = 0;
    for (const auto& entry : bad) expected += entry.second == reason ? 3 : 0;
    EXPECT_EQ(server_->bad_input_count(reason), expected) << server::bad_input_name(reason);
  }
  EXPECT_EQ(server_->live_link_face()->datagrams(), good_sent + 3 * bad.size());
  const std::string metrics = http_request(server_->metrics_port(), "GET", "/metrics");
  EXPECT_EQ(metric(metrics, R"(facerelay_drops_total{reason="live_link_face_wrong_count"})"), 3.0);
  EXPECT_EQ(metric(metrics,
                   R"(facerelay_live_link_face_frames_total{source_id="1000",subject="facial"})"),
            30.0)
      << metrics;

  // Random bytes: counted, never a frame, never a crash.
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<std::size_t> length(0, 400);
  for (int i = 0; i < 500; ++i) {
    std::string noise(length(rng), '\0');
    for (char& c : noise) c = static_cast<char>(byte(rng));
    send_llf_bytes(noise);
    // Paced a little: a burst faster than the daemon drains overflows the socket's
    // receive buffer, and the kernel drops datagrams before anyone can count them.
    if (i % 20 == 19) std::this_thread::sleep_for(1ms);
  }
  send_llf(packet_of_row(take, 40, "device-1", "facial"));
  ++good_sent;
  EXPECT_TRUE(eventually([&] { return frames_of(kFirstSource) == good_sent; }));
  EXPECT_TRUE(eventually(
      [&] { return server_->live_link_face()->datagrams() == good_sent + 3 * bad.size() + 500; }));
}

class StaleLiveLinkFaceTest : public LiveLinkFaceTest {
 protected:
  void configure(server::ServerOptions& options) override {
    timeout_ = std::chrono::milliseconds(100);
    max_devices_ = 2;
    LiveLinkFaceTest::configure(options);
  }
};

TEST_F(StaleLiveLinkFaceTest, ASilentDeviceGoesStaleAndComesBack) {
  const Take take = read_live_link_csv(data_path("takes/arkit/facial.csv"));
  send_llf(packet_of_row(take, 0, "device-1", "facial"));
  ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource) == 1; }));
  ASSERT_TRUE(eventually([&] { return devices().size() == 1 && devices()[0].is_stale; }));
  EXPECT_EQ(devices()[0].stale_count, 1u);
  const std::string metrics = http_request(server_->metrics_port(), "GET", "/metrics");
  EXPECT_EQ(metric(metrics,
                   R"(facerelay_live_link_face_device_stale{source_id="1000",subject="facial"})"),
            1.0);
  send_llf(packet_of_row(take, 1, "device-1", "facial"));
  ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource) == 2; }));
  const server::LiveLinkFaceDevice back = devices()[0];
  // Live again; on a loaded machine it may already have gone stale a second time, which
  // it can only do once it was marked live.
  EXPECT_TRUE(!back.is_stale || back.stale_count == 2) << back.stale_count;
  EXPECT_EQ(back.source_id, kFirstSource);
  EXPECT_EQ(back.revision, 1u) << "the same device keeps its description";
}

TEST_F(StaleLiveLinkFaceTest, ANewDeviceTakesTheSlotStaleTheLongest) {
  const Take take = read_live_link_csv(data_path("takes/arkit/facial.csv"));
  send_llf(packet_of_row(take, 0, "device-a", "a"));
  ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource) == 1; }));
  send_llf(packet_of_row(take, 0, "device-b", "b"));
  ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource + 1) == 1; }));
  ASSERT_TRUE(eventually(
      [&] { return devices().size() == 2 && devices()[0].is_stale && devices()[1].is_stale; }));
  send_llf(packet_of_row(take, 1, "device-b", "b"));  // b was heard last
  ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource + 1) == 2; }));
  send_llf(packet_of_row(take, 0, "device-c", "c"));
  ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource) == 2; }))
      << "c takes a's slot, stale the longest";
  const auto now = devices();
  ASSERT_EQ(now.size(), 2u);
  EXPECT_EQ(now[0].device_id, "device-c");
  EXPECT_EQ(now[0].subject_name, "c");
  EXPECT_EQ(now[0].source_id, kFirstSource);
  EXPECT_EQ(now[0].revision, 2u) << "a new description for the source's new device";
  EXPECT_EQ(now[1].device_id, "device-b");
  EXPECT_EQ(server_->bad_input_count(BadInput::kLiveLinkFaceDeviceLimit), 0u);
}

class LimitedLiveLinkFaceTest : public LiveLinkFaceTest {
 protected:
  void configure(server::ServerOptions& options) override {
    max_devices_ = 2;  // and the long timeout: nothing goes stale during the test
    LiveLinkFaceTest::configure(options);
  }
};

TEST_F(LimitedLiveLinkFaceTest, ADevicePastTheLimitIsDroppedAndCounted) {
  const Take take = read_live_link_csv(data_path("takes/arkit/facial.csv"));
  send_llf(packet_of_row(take, 0, "device-a", "a"));
  send_llf(packet_of_row(take, 0, "device-b", "b"));
  ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource + 1) == 1; }));
  for (int i = 0; i < 5; ++i) send_llf(packet_of_row(take, 0, "device-" + std::to_string(i), "x"));
  send_llf(packet_of_row(take, 1, "device-a", "a"));
  ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource) == 2; }));
  EXPECT_EQ(server_->bad_input_count(BadInput::kLiveLinkFaceDeviceLimit), 5u);
  EXPECT_EQ(devices().size(), 2u);
}

/// The daemon with core's rigs: target_a built once for the suite, with and without the
/// kit's 53 expression shapes (identity-independent, so they are target_a's own).
class CurveDrivenLiveLinkFaceTest : public LiveLinkFaceTest {
 protected:
  static void SetUpTestSuite() {
    const PolygonMesh target = read_obj(ict_kit() / "identities/target_a.obj");
    const MarkerLayout layout = read_marker_layout(ict_kit() / "markers/ict39.json");
    const BuildResult build = build_weights(target, layout, ict_rig_build_options());
    markers_only_ = new Rig(make_rig(target, layout, build, "target_a"));
    model_ = new FaceModel(ict_kit());
    target_ = new Vertices(target.V);
  }
  static void TearDownTestSuite() {
    delete markers_only_;
    delete model_;
    delete target_;
  }
  server::RemapStageFactory factory() const override { return server::core_remap_stage_factory(); }
  void configure(server::ServerOptions& options) override {
    LiveLinkFaceTest::configure(options);
    options.state_directory = rig_path_.parent_path() / "curve_state";  // kept over a restart
  }
  std::string scratch_name() const override { return "facerelay_curve_driven_llf_test"; }

  /// Writes both rigs into the rig directory and registers them: {curves, markers only}.
  std::pair<std::uint32_t, std::uint32_t> register_rigs(TcpClient& control) {
    Rig with_shapes = *markers_only_;
    with_shapes.shapes = ExampleShapes{model_->expression_names(), model_->deltas()};
    const std::filesystem::path dir = rig_path_.parent_path();
    write_rig(dir / "curves.rig", with_shapes);
    write_rig(dir / "markers.rig", *markers_only_);
    std::uint32_t ids[2] = {0, 0};
    const char* names[2] = {"curves", "markers"};
    for (int i = 0; i < 2; ++i) {
      v1::Request request;
      request.mutable_register_rig()->set_name(names[i]);
      request.mutable_register_rig()->set_rig_path(
          (dir / (std::string(names[i]) + ".rig")).string());
      const v1::Reply reply = control.request(request);
      EXPECT_EQ(reply.status(), v1::STATUS_CODE_OK) << reply.message();
      ids[i] = reply.register_rig().rig_id();
    }
    return {ids[0], ids[1]};
  }
  static v1::Reply bind(TcpClient& control, std::uint32_t source, std::uint32_t rig,
                        v1::RigDrive drive) {
    v1::Request request;
    request.mutable_bind_source()->set_source_id(source);
    request.mutable_bind_source()->add_rig_ids(rig);
    request.mutable_bind_source()->set_drive(drive);
    return control.request(request);
  }
  static v1::RigInfo info_of(TcpClient& control, std::uint32_t rig) {
    v1::Request request;
    request.mutable_list_rigs();
    const v1::Reply reply = control.request(request);
    for (const v1::RigInfo& info : reply.list_rigs().rigs())
      if (info.rig_id() == rig) return info;
    ADD_FAILURE() << "no rig " << rig << " in list_rigs";
    return {};
  }

  static Rig* markers_only_;
  static FaceModel* model_;
  static Vertices* target_;
};
Rig* CurveDrivenLiveLinkFaceTest::markers_only_ = nullptr;
FaceModel* CurveDrivenLiveLinkFaceTest::model_ = nullptr;
Vertices* CurveDrivenLiveLinkFaceTest::target_ = nullptr;

TEST_F(CurveDrivenLiveLinkFaceTest, ACurveDrivenRigsFramesAreTheOfflineCurveDrive) {
  TcpClient control(io_, server_->tcp_port());
  ASSERT_TRUE(control.hello("control"));
  const auto [curves_rig, markers_rig] = register_rigs(control);
  EXPECT_TRUE(info_of(control, curves_rig).has_curve_drive());
  EXPECT_FALSE(info_of(control, markers_rig).has_curve_drive());
  EXPECT_EQ(info_of(control, curves_rig).drive(), v1::RIG_DRIVE_MARKERS);

  // Refused, and nothing bound: a rig without shapes, a source that is not Live Link Face.
  const v1::Reply no_shapes = bind(control, kFirstSource, markers_rig, v1::RIG_DRIVE_CURVES);
  EXPECT_EQ(no_shapes.status(), v1::STATUS_CODE_FAILED_PRECONDITION);
  EXPECT_NE(no_shapes.message().find("no curve drive"), std::string::npos) << no_shapes.message();
  const v1::Reply not_llf = bind(control, kFirstSource + 8, curves_rig, v1::RIG_DRIVE_CURVES);
  EXPECT_EQ(not_llf.status(), v1::STATUS_CODE_FAILED_PRECONDITION);
  EXPECT_NE(not_llf.message().find("not a Live Link Face source"), std::string::npos)
      << not_llf.message();
  EXPECT_EQ(info_of(control, curves_rig).source_id(), 0u);
  EXPECT_EQ(info_of(control, markers_rig).source_id(), 0u);

  const v1::Reply bound = bind(control, kFirstSource, curves_rig, v1::RIG_DRIVE_CURVES);
  ASSERT_EQ(bound.status(), v1::STATUS_CODE_OK) << bound.message();
  const v1::RigInfo info = info_of(control, curves_rig);
  EXPECT_EQ(info.drive(), v1::RIG_DRIVE_CURVES);
  EXPECT_EQ(info.source_id(), kFirstSource);

  TcpClient viewer(io_, server_->tcp_port());
  ASSERT_TRUE(viewer.hello("viewer"));
  v1::Request subscribe;
  subscribe.mutable_subscribe()->add_rig_ids(curves_rig);
  ASSERT_EQ(viewer.request(subscribe).status(), v1::STATUS_CODE_OK);

  // Offline: core's CurveDrive on the same float curves, and the truth in double.
  std::vector<std::string> names;
  for (const auto name : wire::live_link_face_curve_names()) names.emplace_back(name);
  const CurveDrive drive(markers_only_->rest,
                         ExampleShapes{model_->expression_names(), model_->deltas()}, names);
  ASSERT_EQ(drive.driven_example_count(), 53u);
  Eigen::VectorXf weights;
  const std::size_t V = markers_only_->vertex_count;
  std::vector<float> expected(3 * V), got(3 * V);
  double largest_truth_cm = 0.0, largest_motion_cm = 0.0;
  // Each datagram's vertex frame is read before the next is sent (a subscriber's queue is
  // bounded: 40 unread frames of 320 kB would overflow it).
  const auto check_next = [&](const wire::LiveLinkFacePacket& sent, std::size_t i) {
    const std::optional<v1::Envelope> envelope = viewer.receive();
    ASSERT_TRUE(envelope && envelope->has_vertex_frame()) << "frame " << i;
    const v1::VertexFrame& frame = envelope->vertex_frame();
    ASSERT_EQ(frame.vertex_count(), V);
    ASSERT_EQ(frame.encoding(), v1::VERTEX_ENCODING_FLOAT32);
    wire::decode_float32(
        {reinterpret_cast<const std::byte*>(frame.payload().data()), frame.payload().size()}, got);
    ASSERT_TRUE(drive.frame(sent.curves, weights, expected));
    EXPECT_EQ(got, expected) << "frame " << i;  // the same float arithmetic, bit for bit
    // And target + Σ w Δ in double: float rounding only.
    Eigen::VectorXd w =
        Eigen::VectorXd::Zero(static_cast<Eigen::Index>(model_->expression_count()));
    for (const ExpressionDrive& d : arkit_to_ict()) {
      const auto c = std::find(names.begin(), names.end(), d.arkit) - names.begin();
      w[model_->expression_index(d.expression)] = sent.curves[static_cast<std::size_t>(c)];
    }
    const Eigen::VectorXd motion = model_->deltas().cast<double>() * w;
    for (std::size_t v = 0; v < V; ++v) {
      for (int a = 0; a < 3; ++a) {
        const auto r = static_cast<Eigen::Index>(3 * v + a);
        const double truth = (*target_)(static_cast<Eigen::Index>(v), a) + motion[r];
        largest_truth_cm = std::max(largest_truth_cm, std::abs(got[3 * v + a] - truth));
        largest_motion_cm = std::max(largest_motion_cm, std::abs(motion[r]));
      }
    }
  };

  // 40 rows of a take, then one header-only datagram (no face), then a face again: no
  // calibration was sent, and the lost frame gives no vertex frame.
  const Take take = read_live_link_csv(data_path("takes/arkit/S88-001.csv"));
  std::vector<wire::LiveLinkFacePacket> sent;
  for (std::size_t f = 0; f < take.frame_count() && sent.size() < 40; f += 3) {
    if (take.frame_valid[f] == 0) continue;
    sent.push_back(packet_of_row(take, f, "device-1", "S88"));
    send_llf(sent.back());
    check_next(sent.back(), sent.size() - 1);
  }
  wire::LiveLinkFacePacket lost = sent.back();
  lost.has_curves = false;
  send_llf(lost);
  ASSERT_TRUE(eventually([&] { return frames_of(kFirstSource) == sent.size() + 1; }));
  sent.push_back(sent.front());
  send_llf(sent.back());
  check_next(sent.back(), sent.size() - 1);  // the face again, not a frame of the lost one
  EXPECT_LT(largest_truth_cm, 1e-4);
  EXPECT_GT(largest_motion_cm, 0.2);  // the face did move
  EXPECT_FALSE(viewer.receive(std::chrono::milliseconds(200)).has_value());
  std::printf(
      "[ curves   ] %zu frames, largest |daemon - (target + sum w delta)| %.3g cm, "
      "largest motion %.3g cm\n",
      sent.size(), largest_truth_cm, largest_motion_cm);
  const v1::GetStatsResult stats = server_->stats();
  for (const v1::RigStats& r : stats.rigs()) {
    if (r.rig_id() != curves_rig) continue;
    EXPECT_EQ(r.frames_applied(), sent.size());
    std::printf(
        "[ curves   ] apply (CurveDrive, 26,719 vertices x 53 shapes) p50 %.3f ms, p99 %.3f ms\n",
        1e-6 * static_cast<double>(r.apply_time_p50_ns()),
        1e-6 * static_cast<double>(r.apply_time_p99_ns()));
  }

  // The drive is kept in the state directory: the restarted daemon drives the rig by curves.
  TearDown();
  udp_.close();  // SetUp opens it again
  SetUp();
  TcpClient again(io_, server_->tcp_port());
  ASSERT_TRUE(again.hello("control"));
  const v1::RigInfo restored = info_of(again, curves_rig);
  EXPECT_EQ(restored.drive(), v1::RIG_DRIVE_CURVES);
  EXPECT_EQ(restored.source_id(), kFirstSource);
  EXPECT_EQ(info_of(again, markers_rig).drive(), v1::RIG_DRIVE_MARKERS);
}

TEST(LiveLinkFaceOptions, FlagsKeysAndTheKitTheyNeed) {
  const auto parsed = server::parse_command_line(
      {"--live-link-face-port", "11111", "--face-kit-directory", "kit", "--face-kit-layout",
       "l.json", "--face-kit-actor", "a.obj", "--live-link-face-source-id", "77",
       "--live-link-face-max-devices", "3", "--live-link-face-timeout-ms", "250"});
  const server::ServerOptions& o = parsed.options;
  ASSERT_TRUE(o.live_link_face_port.has_value());
  EXPECT_EQ(*o.live_link_face_port, 11111);
  EXPECT_EQ(o.face_kit_directory, std::filesystem::path("kit"));
  EXPECT_EQ(o.face_kit_layout, std::filesystem::path("l.json"));
  EXPECT_EQ(o.face_kit_actor, std::filesystem::path("a.obj"));
  EXPECT_EQ(o.live_link_face_source_id, 77u);
  EXPECT_EQ(o.live_link_face_max_devices, 3u);
  EXPECT_EQ(o.live_link_face_timeout, std::chrono::milliseconds(250));
  EXPECT_FALSE(server::ServerOptions::defaults().live_link_face_port.has_value())
      << "off by default";
  EXPECT_FALSE(server::parse_command_line({"--live-link-face-port", "off"})
                   .options.live_link_face_port.has_value());
  try {
    server::parse_command_line({"--live-link-face-port", "11111"});
    ADD_FAILURE() << "a Live Link Face port without a face kit";
  } catch (const server::OptionsError& e) {
    EXPECT_NE(std::string(e.what()).find("--face-kit-directory"), std::string::npos) << e.what();
  }
  EXPECT_THROW(server::parse_command_line({"--live-link-face-max-devices", "0"}),
               server::OptionsError);
}

}  // namespace
}  // namespace facerelay::test
