// The daemon against a hostile client on loopback (issue 13): every limit of
// ServerOptions closes or refuses what it names, counts it by reason, and leaves the
// daemon serving. The real Server in-process on 127.0.0.1 with ephemeral ports, the
// TestRemapStage double as rig, plain blocking sockets as clients. Every wait is bounded
// (poll with a timeout; loops of at most a few hundred steps); timing bounds are
// generous (a limit of 300 ms is checked to act within 5 s).
//
// Also the pure pieces the limits rest on: SequenceTracker's jumps, upload_prefix, the
// new options' parsing.

#include <poll.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cfloat>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <iostream>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

// Built with AddressSanitizer (g++ says so by a macro, clang by a feature).
#if defined(__SANITIZE_ADDRESS__)
#define FACERELAY_TEST_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define FACERELAY_TEST_ASAN 1
#endif
#endif
#ifdef FACERELAY_TEST_ASAN
#include <sanitizer/allocator_interface.h>
#endif

// UBSan's vptr check (-fsanitize=vptr, part of -fsanitize=undefined) links this handler;
// weak, so that it is null in a build without it.
extern "C" void __ubsan_handle_dynamic_type_cache_miss(void*, void*, void*) __attribute__((weak));

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/write.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/framing.h"
#include "proto/wire/marker_packing.h"
#include "proto/wire/sequence_tracker.h"
#include "server/daemon.h"
#include "server/options.h"
#include "server/upload_prefix.h"
#include "test_data.h"
#include "tests/eventually.h"
#include "tests/server/test_remap_stage.h"

namespace {

namespace asio = boost::asio;
namespace fs = std::filesystem;
namespace v1 = facerelay::v1;
namespace wire = facerelay::wire;
using boost::asio::ip::tcp;
using boost::asio::ip::udp;
using facerelay::server::BadInput;
using facerelay::server::Server;
using facerelay::server::ServerOptions;
using namespace std::chrono_literals;

constexpr std::uint32_t kSourceId = 7;
constexpr std::size_t kVertexCount = 20000;
const std::vector<std::string> kMarkers = {"a", "b", "c", "d", "e"};

using facerelay::test::eventually;

std::string delimited(const v1::Envelope& envelope) {
  std::string bytes;
  wire::append_delimited(envelope, bytes);
  return bytes;
}

// `count` delta-int16 subscribe requests of `rig`, pipelined: each reply carries the rig's
// rest pose.
std::string pipelined_int16_subscribes(std::uint32_t rig, int count) {
  std::string pipelined;
  for (int i = 0; i < count; ++i) {
    v1::Envelope e;
    e.mutable_request()->set_request_id(static_cast<std::uint64_t>(i + 1));
    e.mutable_request()->mutable_subscribe()->add_rig_ids(rig);
    e.mutable_request()->mutable_subscribe()->set_encoding(v1::VERTEX_ENCODING_DELTA_INT16);
    pipelined += delimited(e);
  }
  return pipelined;
}

// A blocking client of the Envelope stream; reads wait at most a timeout.
class Client {
 public:
  Client(asio::io_context& io, std::uint16_t port, int receive_buffer = 0) : socket_(io) {
    socket_.open(tcp::v4());
    if (receive_buffer > 0)
      socket_.set_option(asio::socket_base::receive_buffer_size(receive_buffer));
    socket_.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
  }

  void send_bytes(const std::string& bytes) {
    boost::system::error_code ec;
    asio::write(socket_, asio::buffer(bytes), ec);
  }
  void send(const v1::Envelope& envelope) { send_bytes(delimited(envelope)); }

  std::optional<v1::Envelope> receive(std::chrono::milliseconds timeout = 5000ms) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      const wire::DecodeResult result = decoder_.next();
      if (result.status == wire::DecodeStatus::kMessage) {
        v1::Envelope envelope;
        if (!envelope.ParseFromArray(result.message.data(),
                                     static_cast<int>(result.message.size())))
          return std::nullopt;
        return envelope;
      }
      if (result.status == wire::DecodeStatus::kFailed) return std::nullopt;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left <= 0ms) return std::nullopt;
      pollfd fd{socket_.native_handle(), POLLIN, 0};
      if (::poll(&fd, 1, static_cast<int>(left.count())) <= 0) return std::nullopt;
      boost::system::error_code ec;
      const std::size_t n = socket_.read_some(asio::buffer(buffer_), ec);
      if (ec) {
        is_closed_ = true;
        return std::nullopt;
      }
      decoder_.append(std::string_view(buffer_.data(), n));
    }
  }

  // True once the daemon closed the connection (reads end), within `timeout`; whatever
  // arrives before is discarded.
  bool is_closed_by_peer(std::chrono::milliseconds timeout = 5000ms) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (!is_closed_ && std::chrono::steady_clock::now() < deadline) {
      pollfd fd{socket_.native_handle(), POLLIN, 0};
      if (::poll(&fd, 1, 50) <= 0) continue;
      boost::system::error_code ec;
      socket_.read_some(asio::buffer(buffer_), ec);
      if (ec) is_closed_ = true;
    }
    return is_closed_;
  }

  bool hello(const std::string& token = {}) {
    v1::Envelope envelope;
    envelope.mutable_hello()->set_protocol_version(wire::kProtocolVersion);
    envelope.mutable_hello()->set_client_name("hardening-test");
    envelope.mutable_hello()->set_control_token(token);
    send(envelope);
    const auto welcome = receive();
    return welcome && welcome->has_welcome();
  }

  v1::Reply request(v1::Request request) {
    request.set_request_id(++next_request_id_);
    v1::Envelope envelope;
    *envelope.mutable_request() = request;
    send(envelope);
    for (int skipped = 0; skipped < 1000; ++skipped) {
      const auto answer = receive();
      if (!answer) break;
      if (answer->has_reply()) return answer->reply();
    }
    return v1::Reply();
  }

  tcp::socket& socket() { return socket_; }

 private:
  tcp::socket socket_;
  wire::DelimitedDecoder decoder_{wire::DelimitedDecoderOptions{256u << 20}};
  std::vector<char> buffer_ = std::vector<char>(256 * 1024);
  std::uint64_t next_request_id_ = 0;
  bool is_closed_ = false;
};

std::string rig_text(std::size_t vertex_count = kVertexCount) {
  std::string text = "vertices " + std::to_string(vertex_count) + "\nmarkers";
  for (const std::string& m : kMarkers) text += " " + m;
  return text + "\n";
}

// The test double's rig files start with "vertices": its header check.
std::string test_rig_check(std::string_view head) {
  return head.substr(0, 8) == "vertices" ? std::string() : std::string("no 'vertices' line first");
}

v1::StreamDescription description() {
  v1::StreamDescription d;
  d.set_source_id(kSourceId);
  d.set_revision(1);
  d.set_source_name("hardening-source");
  for (const std::string& name : kMarkers) d.add_marker_names(name);
  d.set_unit(v1::LENGTH_UNIT_CENTIMETER);
  return d;
}

// Markers at small exact coordinates, all moved by k along x.
v1::MarkerFrame frame(std::uint64_t sequence, float k) {
  std::vector<float> positions(3 * kMarkers.size());
  for (std::size_t m = 0; m < kMarkers.size(); ++m) {
    for (std::size_t a = 0; a < 3; ++a) positions[3 * m + a] = static_cast<float>(3 * m + a) - 4.0f;
    positions[3 * m] += k;
  }
  v1::MarkerFrame f;
  f.set_source_id(kSourceId);
  f.set_description_revision(1);
  f.set_sequence(sequence);
  wire::pack_markers(positions, f);
  return f;
}

class HardeningTest : public ::testing::Test {
 protected:
  void SetUp() override {
    spdlog::set_level(spdlog::level::off);
    const std::string test = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    root_ = facerelay::test::scratch_dir("facerelay_hardening_test") / test;
    fs::remove_all(root_);
    rig_directory_ = root_ / "rigs";
    fs::create_directories(rig_directory_);
    rig_path_ = rig_directory_ / "target_a.txt";
    std::ofstream(rig_path_) << rig_text();
    options_ = ServerOptions::defaults();
    options_.marker_filter =
        facerelay::server::MarkerFilter::none;  // exact values (ingest_test: the filter)
    options_.bind_address = "127.0.0.1";
    options_.udp_port = 0;
    options_.tcp_port = 0;
    options_.metrics_port = 0;
    options_.worker_threads = 2;
    options_.rig_directory = rig_directory_;
    udp_.open(udp::v4());
  }

  void TearDown() override {
    stop();
    fs::remove_all(root_);
  }

  void start(facerelay::server::RemapStageFactory factory = facerelay::test::load_test_rig) {
    server_ = std::make_unique<Server>(options_, std::move(factory), test_rig_check);
    stopped_ = std::async(std::launch::async, [s = server_.get()] { s->run(); });
    udp_target_ = udp::endpoint(asio::ip::make_address("127.0.0.1"), server_->udp_port());
  }

  void stop() {
    if (!server_) return;
    server_->stop();
    if (stopped_.wait_for(10s) != std::future_status::ready) {
      ADD_FAILURE() << "the server did not stop within 10 s";
      (void)server_.release();
      std::abort();
    }
    stopped_.get();
    server_.reset();
  }

  std::uint16_t port() const { return server_->tcp_port(); }
  std::uint64_t count(BadInput reason) const { return server_->bad_input_count(reason); }

  void send_udp(const google::protobuf::Message& content) {
    v1::Datagram d;
    if (const auto* f = dynamic_cast<const v1::MarkerFrame*>(&content)) {
      *d.mutable_marker_frame() = *f;
    } else {
      *d.mutable_stream_description() = dynamic_cast<const v1::StreamDescription&>(content);
    }
    const std::string bytes = d.SerializeAsString();
    udp_.send_to(asio::buffer(bytes), udp_target_);
  }

  // A fresh control connection says Hello and gets a list_rigs reply within `bound`.
  bool answers_control(std::chrono::milliseconds bound = 2000ms) {
    Client c(io_, port());
    const auto start = std::chrono::steady_clock::now();
    if (!c.hello()) return false;
    v1::Request r;
    r.mutable_list_rigs();
    const v1::Reply reply = c.request(r);
    return reply.status() == v1::STATUS_CODE_OK && std::chrono::steady_clock::now() - start < bound;
  }

  v1::Reply register_path(Client& c, const std::string& name, const std::string& path) {
    v1::Request r;
    r.mutable_register_rig()->set_name(name);
    r.mutable_register_rig()->set_rig_path(path);
    return c.request(r);
  }

  v1::Reply register_upload(Client& c, const std::string& name, const std::string& bytes) {
    v1::Request r;
    r.mutable_register_rig()->set_name(name);
    r.mutable_register_rig()->mutable_upload()->set_rig_file(bytes);
    return c.request(r);
  }

  // Registers target_a, binds the source, describes it and calibrates on frame 1.
  std::uint32_t set_up_rig(Client& control) {
    const v1::Reply registered = register_path(control, "target_a", "target_a.txt");
    EXPECT_EQ(registered.status(), v1::STATUS_CODE_OK) << registered.message();
    const std::uint32_t rig_id = registered.register_rig().rig_id();
    v1::Request r;
    r.mutable_bind_source()->set_source_id(kSourceId);
    r.mutable_bind_source()->add_rig_ids(rig_id);
    EXPECT_EQ(control.request(r).status(), v1::STATUS_CODE_OK);
    send_udp(description());
    send_udp(frame(1, 0.0f));
    EXPECT_TRUE(eventually([&] {
      const v1::GetStatsResult stats = server_->stats();
      for (const auto& s : stats.sources())
        if (s.source_id() == kSourceId && s.frames_received() >= 1) return true;
      return false;
    }));
    r.Clear();
    r.mutable_calibrate_actor()->set_source_id(kSourceId);
    r.mutable_calibrate_actor()->mutable_current_frame();
    const v1::Reply calibrated = control.request(r);
    EXPECT_EQ(calibrated.status(), v1::STATUS_CODE_OK) << calibrated.message();
    return rig_id;
  }

  v1::Reply subscribe(Client& c, std::uint32_t rig_id,
                      v1::VertexEncoding encoding = v1::VERTEX_ENCODING_FLOAT32) {
    v1::Request r;
    r.mutable_subscribe()->add_rig_ids(rig_id);
    r.mutable_subscribe()->set_encoding(encoding);
    return c.request(r);
  }

  // The next vertex frame on `c`, skipping replies.
  std::optional<v1::VertexFrame> next_frame(Client& c) {
    for (int i = 0; i < 100; ++i) {
      const auto e = c.receive(3000ms);
      if (!e) return std::nullopt;
      if (e->has_vertex_frame()) return e->vertex_frame();
    }
    return std::nullopt;
  }

  fs::path root_;
  fs::path rig_directory_;
  fs::path rig_path_;
  ServerOptions options_;
  std::unique_ptr<Server> server_;
  std::future<void> stopped_;
  asio::io_context io_;
  udp::socket udp_{io_};
  udp::endpoint udp_target_;
};

// ---------------------------------------------------------------------------------------
// Connections

TEST_F(HardeningTest, ConnectionsPastTheCapAreRefusedWithAReply) {
  options_.max_connections = 4;
  start();
  std::vector<std::unique_ptr<Client>> held;
  for (int i = 0; i < 4; ++i) {
    held.push_back(std::make_unique<Client>(io_, port()));
    ASSERT_TRUE(held.back()->hello());
  }
  Client refused(io_, port());
  const auto reply = refused.receive();
  ASSERT_TRUE(reply && reply->has_reply());
  EXPECT_EQ(reply->reply().status(), v1::STATUS_CODE_RESOURCE_EXHAUSTED);
  EXPECT_NE(reply->reply().message().find("max_connections 4"), std::string::npos)
      << reply->reply().message();
  EXPECT_TRUE(refused.is_closed_by_peer());
  EXPECT_EQ(count(BadInput::kConnectionLimit), 1u);
  held.pop_back();  // a closed connection makes room
  EXPECT_TRUE(eventually([&] { return server_->session_count() < 4; }));
  EXPECT_TRUE(answers_control());
}

// Past the descriptor limit accept fails; the daemon backs off (10 ms doubling to 1 s)
// instead of retrying at once, and serves again once descriptors are free.
TEST_F(HardeningTest, AcceptErrorsBackOffAndTheDaemonRecovers) {
  // UBSan's vptr check reads each vtable's prefix only after testing that its memory is
  // readable by writing it into a new pipe (compiler-rt's IsAccessibleMemoryRange); with
  // every descriptor taken, pipe() fails and the check reports "invalid vptr" on objects
  // that are fine. The test runs in the normal build and under ThreadSanitizer.
  if (__ubsan_handle_dynamic_type_cache_miss != nullptr) {
    GTEST_SKIP() << "UBSan's vptr check needs a free descriptor per check (false reports "
                    "once this test has used them all)";
  }
  start();
  rlimit saved{};
  ASSERT_EQ(::getrlimit(RLIMIT_NOFILE, &saved), 0);
  // The lowest free descriptor number tells how many are open (roughly).
  const int probe = ::dup(0);
  ASSERT_GE(probe, 0);
  ::close(probe);
  rlimit lowered = saved;
  lowered.rlim_cur = static_cast<rlim_t>(probe + 24);
  ASSERT_EQ(::setrlimit(RLIMIT_NOFILE, &lowered), 0);
  std::vector<std::unique_ptr<tcp::socket>> flood;
  for (int i = 0; i < 40; ++i) {
    auto s = std::make_unique<tcp::socket>(io_);
    boost::system::error_code ec;
    s->open(tcp::v4(), ec);
    if (ec) break;  // this process is out of descriptors too
    s->connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port()), ec);
    if (ec) break;
    flood.push_back(std::move(s));
  }
  std::this_thread::sleep_for(1500ms);
  const std::uint64_t errors = count(BadInput::kAcceptError);
  flood.clear();
  ASSERT_EQ(::setrlimit(RLIMIT_NOFILE, &saved), 0);
  EXPECT_GE(errors, 1u) << "the flood did not exhaust the descriptors";
  // A spinning accept loop fails hundreds of thousands of times in 1.5 s.
  EXPECT_LE(errors, 30u);
  EXPECT_TRUE(eventually([&] { return answers_control(); }, 5000ms));
}

TEST_F(HardeningTest, HandshakeIdleAndMessageTimeoutsCloseTheirConnections) {
  options_.handshake_timeout = 300ms;
  options_.idle_timeout = 600ms;
  options_.message_timeout = 300ms;
  start();
  Client silent(io_, port());
  EXPECT_TRUE(silent.is_closed_by_peer(5000ms));
  EXPECT_EQ(count(BadInput::kHandshakeTimeout), 1u);

  Client idle(io_, port());
  ASSERT_TRUE(idle.hello());
  EXPECT_TRUE(idle.is_closed_by_peer(5000ms));
  EXPECT_EQ(count(BadInput::kIdleTimeout), 1u);

  Client half(io_, port());
  ASSERT_TRUE(half.hello());
  half.send_bytes(std::string("\xe8\x07", 2) + std::string(10, 'x'));  // 10 of 1000 bytes
  EXPECT_TRUE(half.is_closed_by_peer(5000ms));
  EXPECT_EQ(count(BadInput::kMessageTimeout), 1u);

  // A subscriber that sends nothing is no idle connection.
  Client control(io_, port());
  ASSERT_TRUE(control.hello());
  const std::uint32_t rig = set_up_rig(control);
  Client subscriber(io_, port());
  ASSERT_TRUE(subscriber.hello());
  ASSERT_EQ(subscribe(subscriber, rig).status(), v1::STATUS_CODE_OK);
  EXPECT_FALSE(subscriber.is_closed_by_peer(1500ms));
  EXPECT_TRUE(answers_control());
}

// ---------------------------------------------------------------------------------------
// Message sizes and buffered bytes

TEST_F(HardeningTest, OnlyAnUploadMayBeLongerThanMaxMessageSize) {
  options_.max_message_size = 64 * 1024;
  options_.max_upload_size = 4u << 20;
  start();
  // A Hello announcing 1 MiB: closed before its bytes are buffered.
  Client big(io_, port());
  ASSERT_TRUE(big.hello());
  v1::Envelope request;
  request.mutable_request()->set_request_id(1);
  request.mutable_request()->mutable_list_rigs();
  std::string bytes(5, '\0');
  const std::size_t prefix =
      wire::write_varint32(1u << 20, {reinterpret_cast<std::byte*>(bytes.data()), bytes.size()});
  bytes.resize(prefix);
  big.send_bytes(bytes + request.SerializeAsString());
  EXPECT_TRUE(big.is_closed_by_peer());
  EXPECT_EQ(count(BadInput::kMessageTooLarge), 1u);

  // An upload of 1 MiB (the double ignores unknown lines) is served.
  Client uploader(io_, port());
  ASSERT_TRUE(uploader.hello());
  const std::string padded = rig_text() + "padding " + std::string(1u << 20, 'p') + "\n";
  const v1::Reply uploaded = register_upload(uploader, "big", padded);
  EXPECT_EQ(uploaded.status(), v1::STATUS_CODE_OK) << uploaded.message();
  // An upload past max_upload_size is not.
  const std::string too_big = rig_text() + "padding " + std::string(5u << 20, 'p') + "\n";
  v1::Envelope upload;
  upload.mutable_request()->set_request_id(9);
  upload.mutable_request()->mutable_register_rig()->set_name("too_big");
  upload.mutable_request()->mutable_register_rig()->mutable_upload()->set_rig_file(too_big);
  uploader.send(upload);
  EXPECT_TRUE(uploader.is_closed_by_peer());
  EXPECT_EQ(count(BadInput::kMessageTooLarge), 2u);
  EXPECT_TRUE(answers_control());
}

TEST_F(HardeningTest, IncompleteMessagesShareOneBudget) {
  options_.max_upload_size = 16u << 20;
  options_.max_buffered_bytes = 3u << 20;
  start();
  // Each connection starts an 8 MiB upload and sends 1 MiB of it.
  v1::Envelope upload;
  upload.mutable_request()->set_request_id(1);
  upload.mutable_request()->mutable_register_rig()->set_name("partial");
  upload.mutable_request()->mutable_register_rig()->mutable_upload()->set_rig_file(
      std::string(8u << 20, 'u'));
  const std::string first_mebibyte = delimited(upload).substr(0, 1u << 20);
  std::vector<std::unique_ptr<Client>> clients;
  for (int i = 0; i < 5; ++i) {
    clients.push_back(std::make_unique<Client>(io_, port()));
    ASSERT_TRUE(clients.back()->hello());
    clients.back()->send_bytes(first_mebibyte);
  }
  EXPECT_TRUE(eventually([&] { return count(BadInput::kBufferBudget) >= 2; }));
  std::this_thread::sleep_for(200ms);
  EXPECT_LE(server_->buffered_bytes(), options_.max_buffered_bytes);
  int closed = 0;
  for (auto& c : clients) closed += c->is_closed_by_peer(200ms) ? 1 : 0;
  EXPECT_GE(closed, 2);
  clients.clear();
  EXPECT_TRUE(eventually([&] { return server_->buffered_bytes() == 0; }));
  EXPECT_TRUE(answers_control());
}

TEST_F(HardeningTest, RepliesUnreadPastTheirBoundCloseTheConnection) {
  options_.max_reply_bytes = 1u << 20;
  start();
  Client control(io_, port());
  ASSERT_TRUE(control.hello());
  const std::uint32_t rig = set_up_rig(control);
  // int16 subscriptions: each reply carries the 240 kB rest pose; never read.
  Client hog(io_, port(), 4096);
  ASSERT_TRUE(hog.hello());
  hog.send_bytes(pipelined_int16_subscribes(rig, 200));
  EXPECT_TRUE(eventually([&] { return count(BadInput::kReplyBacklog) == 1; }));
  EXPECT_TRUE(answers_control());
}

// ---------------------------------------------------------------------------------------
// Marker frames

TEST_F(HardeningTest, ASpoofedHugeSequenceDoesNotSilenceTheSource) {
  start();
  Client control(io_, port());
  ASSERT_TRUE(control.hello());
  const std::uint32_t rig = set_up_rig(control);
  Client subscriber(io_, port());
  ASSERT_TRUE(subscriber.hello());
  ASSERT_EQ(subscribe(subscriber, rig).status(), v1::STATUS_CODE_OK);
  send_udp(frame(2, 1.0f));
  ASSERT_TRUE(next_frame(subscriber));
  send_udp(frame(std::uint64_t{1} << 63, 2.0f));
  for (std::uint64_t s = 3; s < 8; ++s) {
    send_udp(frame(s, static_cast<float>(s)));
    const auto f = next_frame(subscriber);
    ASSERT_TRUE(f) << "frame " << s << " did not arrive";
    EXPECT_EQ(f->source_sequence(), s);
  }
  EXPECT_EQ(count(BadInput::kSequenceJump), 1u);
  EXPECT_EQ(count(BadInput::kStaleFrame), 0u);
}

TEST_F(HardeningTest, AbsurdMarkersAreInvalidAndCounted) {
  start();
  Client control(io_, port());
  ASSERT_TRUE(control.hello());
  const std::uint32_t rig = set_up_rig(control);
  Client subscriber(io_, port());
  ASSERT_TRUE(subscriber.hello());
  ASSERT_EQ(subscribe(subscriber, rig).status(), v1::STATUS_CODE_OK);
  const float absurd[] = {1e30f, FLT_MAX, -1e7f, 500.0f};  // 500 cm: beyond 10 radii
  std::uint64_t sequence = 2;
  for (const float value : absurd) {
    v1::MarkerFrame f = frame(sequence++, 1.0f);
    std::memcpy(f.mutable_positions()->data() + sizeof(float), &value, sizeof(float));
    send_udp(f);
    const auto out = next_frame(subscriber);
    ASSERT_TRUE(out);
    std::vector<float> v(3 * out->vertex_count());
    std::memcpy(v.data(), out->payload().data(), v.size() * sizeof(float));
    float largest = 0.0f;
    for (const float x : v) largest = std::max(largest, std::abs(x));
    // Rest coordinates reach 10,000 (0.5 × 19,999); one frame's motion is 1.
    EXPECT_LT(largest, 10002.0f) << "marker value " << value;
  }
  EXPECT_EQ(count(BadInput::kImplausibleMarkers), 4u);
}

// ---------------------------------------------------------------------------------------
// Access control

TEST_F(HardeningTest, TheControlTokenGuardsRequests) {
  const fs::path token_file = root_ / "token";
  std::ofstream(token_file) << "  0123456789abcdef-token \n";
  options_.control_token_file = token_file;
  start();
  Client stranger(io_, port());
  ASSERT_TRUE(stranger.hello());
  v1::Request list;
  list.mutable_list_rigs();
  EXPECT_EQ(stranger.request(list).status(), v1::STATUS_CODE_PERMISSION_DENIED);
  EXPECT_EQ(count(BadInput::kUnauthorized), 1u);

  Client wrong(io_, port());
  v1::Envelope hello;
  hello.mutable_hello()->set_protocol_version(wire::kProtocolVersion);
  hello.mutable_hello()->set_control_token("0123456789abcdef-tokem");
  wrong.send(hello);
  const auto refusal = wrong.receive();
  ASSERT_TRUE(refusal && refusal->has_reply());
  EXPECT_EQ(refusal->reply().status(), v1::STATUS_CODE_PERMISSION_DENIED);
  EXPECT_TRUE(wrong.is_closed_by_peer());
  EXPECT_EQ(count(BadInput::kUnauthorized), 2u);

  Client owner(io_, port());
  ASSERT_TRUE(owner.hello("0123456789abcdef-token"));
  EXPECT_EQ(owner.request(list).status(), v1::STATUS_CODE_OK);
}

TEST_F(HardeningTest, AnEmptyOrMissingTokenFileStopsTheStart) {
  options_.control_token_file = root_ / "absent";
  EXPECT_THROW(Server(options_, facerelay::test::load_test_rig), std::exception);
  std::ofstream(root_ / "empty") << " \n";
  options_.control_token_file = root_ / "empty";
  EXPECT_THROW(Server(options_, facerelay::test::load_test_rig), std::exception);
}

// ---------------------------------------------------------------------------------------
// Rig files

TEST_F(HardeningTest, RigPathsAreConfinedToTheRigDirectory) {
  options_.state_directory = root_ / "state";
  options_.max_rig_file_size = 4096;
  start();
  const fs::path outside = root_ / "secret.txt";
  std::ofstream(outside) << "root:SECRETHASH:19000:0:99999:7:::\n";
  fs::create_symlink(outside, rig_directory_ / "escape.txt");
  std::ofstream(rig_directory_ / "not_a_rig.txt") << "root:SECRETHASH\n";
  std::ofstream(rig_directory_ / "huge.txt") << rig_text() << std::string(8192, '#') << "\n";

  Client c(io_, port());
  ASSERT_TRUE(c.hello());
  const v1::Reply missing = register_path(c, "m", "absent.txt");
  EXPECT_EQ(missing.status(), v1::STATUS_CODE_NOT_FOUND);
  for (const std::string& path : {outside.string(), std::string("../secret.txt"),
                                  std::string("escape.txt"), std::string("/etc/passwd")}) {
    const v1::Reply r = register_path(c, "x", path);
    EXPECT_EQ(r.status(), v1::STATUS_CODE_NOT_FOUND) << path << ": " << r.message();
    EXPECT_EQ(r.message().find("SECRET"), std::string::npos) << r.message();
  }
  const v1::Reply not_a_rig = register_path(c, "x", "not_a_rig.txt");
  EXPECT_EQ(not_a_rig.status(), v1::STATUS_CODE_INVALID_ARGUMENT) << not_a_rig.message();
  EXPECT_EQ(not_a_rig.message().find("root"), std::string::npos) << not_a_rig.message();
  const v1::Reply huge = register_path(c, "x", "huge.txt");
  EXPECT_EQ(huge.status(), v1::STATUS_CODE_INVALID_ARGUMENT) << huge.message();
  EXPECT_NE(huge.message().find("max_rig_file_size"), std::string::npos) << huge.message();
  EXPECT_EQ(count(BadInput::kRigPathRefused), 7u);
  // Nothing was copied into the state directory.
  for (const auto& entry : fs::directory_iterator(options_.state_directory / "rigs"))
    ADD_FAILURE() << "left in the state directory: " << entry.path().filename();
  // A good path inside still works, absolute or relative.
  EXPECT_EQ(register_path(c, "a", "target_a.txt").status(), v1::STATUS_CODE_OK);
  EXPECT_EQ(register_path(c, "b", rig_path_.string()).status(), v1::STATUS_CODE_OK);
}

TEST_F(HardeningTest, WithoutARigDirectoryRigPathsAreRefused) {
  options_.rig_directory.clear();
  start();
  Client c(io_, port());
  ASSERT_TRUE(c.hello());
  const v1::Reply r = register_path(c, "a", rig_path_.string());
  EXPECT_EQ(r.status(), v1::STATUS_CODE_FAILED_PRECONDITION) << r.message();
  EXPECT_EQ(register_upload(c, "a", rig_text()).status(), v1::STATUS_CODE_OK);
}

// The factory sees the staged file: private (0600), inside the state directory, of a
// name nobody could plant a symlink at; refusals name no absolute path of the daemon.
TEST_F(HardeningTest, UploadsAreStagedPrivatelyInsideTheStateDirectory) {
  options_.state_directory = root_ / "state";
  std::vector<std::pair<fs::path, unsigned>> seen;
  std::mutex seen_mutex;
  start([&](const fs::path& path) {
    struct stat st {};
    ::stat(path.c_str(), &st);
    {
      std::lock_guard lock(seen_mutex);
      seen.emplace_back(path, static_cast<unsigned>(st.st_mode & 0777));
    }
    return facerelay::test::load_test_rig(path);
  });
  // Where the daemon staged uploads before: a symlink planted there must not be followed.
  const fs::path victim = root_ / "victim.txt";
  std::ofstream(victim) << "untouched\n";
  for (std::uint32_t id = 1; id <= 3; ++id) {
    const fs::path planted =
        fs::temp_directory_path() /
        ("facerelayd-upload-" + std::to_string(::getpid()) + "-" + std::to_string(id) + ".rig");
    std::error_code ignored;
    fs::remove(planted, ignored);
    fs::create_symlink(victim, planted, ignored);
  }
  Client c(io_, port());
  ASSERT_TRUE(c.hello());
  EXPECT_EQ(register_upload(c, "up", rig_text()).status(), v1::STATUS_CODE_OK);
  const v1::Reply bad = register_upload(c, "bad", "vertices 0\n");
  EXPECT_EQ(bad.status(), v1::STATUS_CODE_INVALID_ARGUMENT);
  EXPECT_EQ(bad.message().find(fs::absolute(options_.state_directory).string()), std::string::npos)
      << bad.message();
  EXPECT_EQ(bad.message().find(root_.string()), std::string::npos) << bad.message();
  for (std::uint32_t id = 1; id <= 3; ++id) {
    std::error_code ignored;
    fs::remove(fs::temp_directory_path() / ("facerelayd-upload-" + std::to_string(::getpid()) +
                                            "-" + std::to_string(id) + ".rig"),
               ignored);
  }
  std::ifstream in(victim);
  std::string text;
  std::getline(in, text);
  EXPECT_EQ(text, "untouched");
  std::lock_guard lock(seen_mutex);
  ASSERT_EQ(seen.size(), 2u);
  const std::string rigs = fs::canonical(options_.state_directory / "rigs").string();
  for (const auto& [path, mode] : seen) {
    EXPECT_EQ(fs::canonical(path.parent_path()).string(), rigs) << path;
    EXPECT_EQ(path.extension(), ".tmp") << path;
    EXPECT_EQ(mode, 0600u) << path;
  }
  // The accepted one now sits at rigs/<id>.rig, the refused one nowhere.
  EXPECT_TRUE(fs::exists(options_.state_directory / "rigs" / "1.rig"));
  std::size_t files = 0;
  for (const auto& entry : fs::directory_iterator(options_.state_directory / "rigs")) {
    (void)entry;
    ++files;
  }
  EXPECT_EQ(files, 2u);  // 1.rig and 1.record
}

TEST_F(HardeningTest, OrphanRigFilesAreRemovedAtStart) {
  options_.state_directory = root_ / "state";
  start();
  {
    Client c(io_, port());
    ASSERT_TRUE(c.hello());
    ASSERT_EQ(register_upload(c, "kept", rig_text()).status(), v1::STATUS_CODE_OK);
  }
  stop();
  std::ofstream(options_.state_directory / "rigs" / "7.rig") << rig_text();  // no record
  start();
  EXPECT_FALSE(fs::exists(options_.state_directory / "rigs" / "7.rig"));
  EXPECT_TRUE(fs::exists(options_.state_directory / "rigs" / "1.rig"));
  Client c(io_, port());
  ASSERT_TRUE(c.hello());
  v1::Request list;
  list.mutable_list_rigs();
  EXPECT_EQ(c.request(list).list_rigs().rigs_size(), 1);
}

// ---------------------------------------------------------------------------------------
// Metrics

std::string http_get(asio::io_context& io, std::uint16_t port) {
  tcp::socket s(io);
  s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
  const std::string request = "GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
  asio::write(s, asio::buffer(request));
  std::string response;
  std::vector<char> buffer(64 * 1024);
  for (int i = 0; i < 1000; ++i) {
    pollfd fd{s.native_handle(), POLLIN, 0};
    if (::poll(&fd, 1, 3000) <= 0) break;
    boost::system::error_code ec;
    const std::size_t n = s.read_some(asio::buffer(buffer), ec);
    response.append(buffer.data(), n);
    if (ec) break;
  }
  return response;
}

TEST_F(HardeningTest, AScrapeGetsThroughWhileIdleConnectionsWait) {
  start();
  std::vector<std::unique_ptr<tcp::socket>> idle;
  for (int i = 0; i < 40; ++i) {
    auto s = std::make_unique<tcp::socket>(io_);
    s->connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), server_->metrics_port()));
    idle.push_back(std::move(s));
  }
  std::this_thread::sleep_for(300ms);
  const auto start_time = std::chrono::steady_clock::now();
  const std::string response = http_get(io_, server_->metrics_port());
  EXPECT_NE(response.find("200 OK"), std::string::npos) << response.substr(0, 200);
  EXPECT_NE(response.find("reason=\"metrics_evicted\""), std::string::npos);
  EXPECT_LT(std::chrono::steady_clock::now() - start_time, 3s);
  EXPECT_GE(count(BadInput::kMetricsEvicted), 1u);
}

// ---------------------------------------------------------------------------------------
// The fault test: a good source (UDP, 100 frames/s) and a good subscriber run while a
// hostile client makes each attack in turn. Stated bounds, generous so that a loaded
// machine does not fail them: the good subscriber receives at least 90 % of the frames
// sent during each attack and no gap in source_sequence exceeds 50 frames (0.5 s); the
// process's RSS (test and daemon together) grows by less than 200 MiB over all attacks;
// a fresh control connection is answered (Hello, list_rigs) within 1 s throughout. The
// measured figures are printed as the table.

void append_varint(std::uint64_t value, std::string& out) {
  while (value >= 0x80) {
    out += static_cast<char>((value & 0x7f) | 0x80);
    value >>= 7;
  }
  out += static_cast<char>(value);
}

std::size_t varint_size(std::uint64_t value) {
  std::string bytes;
  append_varint(value, bytes);
  return bytes.size();
}

// The first `sent` bytes of a delimited register_rig upload of a `file_size`-byte rig
// file, without building it: Envelope{request{request_id 1, register_rig{name "partial",
// upload{rig_file}}}}.
std::string upload_head(std::uint64_t file_size, std::size_t sent) {
  const std::uint64_t upload = 1 + varint_size(file_size) + file_size;
  const std::uint64_t register_rig = 9 + 1 + varint_size(upload) + upload;
  const std::uint64_t request = 2 + 1 + varint_size(register_rig) + register_rig;
  const std::uint64_t envelope = 1 + varint_size(request) + request;
  std::string out;
  append_varint(envelope, out);
  out += '\x12';
  append_varint(request, out);
  out += "\x08\x01\x12";
  append_varint(register_rig, out);
  out += "\x0a\x07partial\x1a";
  append_varint(upload, out);
  out += '\x0a';
  append_varint(file_size, out);
  out.resize(sent, 'u');
  return out;
}

long rss_kib() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

// What the process holds of the heap, in KiB, for the bound after the attacks: RSS, but
// under AddressSanitizer its allocator's count of live bytes, since ASan keeps freed
// blocks in its quarantine (256 MiB by default) and RSS then grows by that much without
// the daemon holding anything (275 MiB over the start were seen under scripts/sanitize.sh).
long held_kib() {
#ifdef FACERELAY_TEST_ASAN
  return static_cast<long>(__sanitizer_get_current_allocated_bytes() / 1024);
#else
  return rss_kib();
#endif
}

long open_fds() {
  long n = 0;
  for (const auto& entry : fs::directory_iterator("/proc/self/fd")) {
    (void)entry;
    ++n;
  }
  return n;
}

TEST_F(HardeningTest, TheGoodStreamSurvivesEveryAttack) {
  std::ofstream(rig_path_) << rig_text(2000);
  options_.max_connections = 64;
  options_.max_buffered_bytes = 16u << 20;
  options_.max_reply_bytes = 1u << 20;
  options_.handshake_timeout = 500ms;
  options_.message_timeout = 1000ms;
  options_.subscriber_queue_depth = 32;
  start();
  Client control(io_, port());
  ASSERT_TRUE(control.hello());
  const std::uint32_t rig = set_up_rig(control);
  Client subscriber(io_, port());
  ASSERT_TRUE(subscriber.hello());
  ASSERT_EQ(subscribe(subscriber, rig).status(), v1::STATUS_CODE_OK);

  std::atomic<bool> is_running{true};
  std::atomic<std::uint64_t> next_sequence{2};
  std::thread source([&] {
    asio::io_context io;
    udp::socket socket(io);
    socket.open(udp::v4());
    for (int i = 0; i < 6000 && is_running.load(); ++i) {  // at most 60 s
      const std::uint64_t s = next_sequence.fetch_add(1);
      v1::Datagram d;
      *d.mutable_marker_frame() = frame(s, static_cast<float>(s % 7));
      const std::string bytes = d.SerializeAsString();
      boost::system::error_code ec;
      socket.send_to(asio::buffer(bytes), udp_target_, 0, ec);
      std::this_thread::sleep_for(10ms);
    }
  });
  std::mutex received_mutex;
  std::vector<std::uint64_t> received;  // source sequences, in arrival order
  std::thread reader([&] {
    for (int i = 0; i < 20000 && is_running.load(); ++i) {
      const auto e = subscriber.receive(200ms);
      if (!e || !e->has_vertex_frame()) continue;
      std::lock_guard lock(received_mutex);
      received.push_back(e->vertex_frame().source_sequence());
    }
  });

  struct Row {
    std::string attack;
    std::uint64_t sent = 0;
    std::uint64_t got = 0;
    std::uint64_t max_gap = 0;
    long rss_before = 0;
    long rss_after = 0;
    long fds_after = 0;
    double control_ms = 0;
    std::string outcome;
  };
  std::vector<Row> rows;
  const long rss_start = rss_kib();
  const long held_start = held_kib();
  const auto run = [&](const std::string& name, const std::function<std::string()>& attack) {
    Row row;
    row.attack = name;
    row.rss_before = rss_kib();
    std::size_t first;
    {
      std::lock_guard lock(received_mutex);
      first = received.size();
    }
    const std::uint64_t first_sent = next_sequence.load();
    std::atomic<bool> is_attacking{true};
    double worst_ms = 0;
    std::thread prober([&] {
      for (int i = 0; i < 200 && is_attacking.load(); ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        const bool ok = answers_control(5000ms);
        const double ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
        worst_ms = std::max(worst_ms, ok ? ms : 1e9);
        std::this_thread::sleep_for(50ms);
      }
    });
    row.outcome = attack();
    std::this_thread::sleep_for(300ms);
    is_attacking.store(false);
    prober.join();
    row.control_ms = worst_ms;
    row.sent = next_sequence.load() - first_sent;
    {
      std::lock_guard lock(received_mutex);
      row.got = received.size() - first;
      for (std::size_t i = std::max<std::size_t>(first, 1); i < received.size(); ++i) {
        if (received[i] > received[i - 1])
          row.max_gap = std::max(row.max_gap, received[i] - received[i - 1] - 1);
      }
    }
    row.rss_after = rss_kib();
    row.fds_after = open_fds();
    rows.push_back(row);
  };

  run("300 idle connections (cap 64)", [&] {
    std::vector<std::unique_ptr<tcp::socket>> held;
    for (int i = 0; i < 300; ++i) {
      auto s = std::make_unique<tcp::socket>(io_);
      boost::system::error_code ec;
      s->connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port()), ec);
      if (!ec) held.push_back(std::move(s));
    }
    std::this_thread::sleep_for(1000ms);
    return "refused " + std::to_string(count(BadInput::kConnectionLimit)) +
           ", handshake timeouts " + std::to_string(count(BadInput::kHandshakeTimeout));
  });
  run("8 partial 64 MiB uploads, 4 MiB sent each", [&] {
    const std::string head = upload_head(60u << 20, 4u << 20);
    std::vector<std::unique_ptr<Client>> clients;
    for (int i = 0; i < 8; ++i) {
      clients.push_back(std::make_unique<Client>(io_, port()));
      if (!clients.back()->hello()) continue;
      clients.back()->send_bytes(head);
    }
    std::this_thread::sleep_for(1500ms);
    return "budget closes " + std::to_string(count(BadInput::kBufferBudget)) + ", timeouts " +
           std::to_string(count(BadInput::kMessageTimeout)) + ", buffered now " +
           std::to_string(server_->buffered_bytes());
  });
  run("50 declared 60 MiB Hellos, nothing sent", [&] {
    std::vector<std::unique_ptr<Client>> clients;
    for (int i = 0; i < 50; ++i) {
      clients.push_back(std::make_unique<Client>(io_, port()));
      clients.back()->send_bytes("\x80\x80\x80\x1e");  // 60 MiB
    }
    std::this_thread::sleep_for(1000ms);
    return "message_too_large " + std::to_string(count(BadInput::kMessageTooLarge));
  });
  run("200 pipelined int16 subscribes, never read", [&] {
    Client hog(io_, port(), 4096);
    if (!hog.hello()) return std::string("no hello");
    hog.send_bytes(pipelined_int16_subscribes(rig, 200));
    eventually([&] { return count(BadInput::kReplyBacklog) >= 1; }, 3000ms);
    return "reply_backlog closes " + std::to_string(count(BadInput::kReplyBacklog));
  });
  run("one spoofed frame, sequence 2^63", [&] {
    send_udp(frame(std::uint64_t{1} << 63, 1.0f));
    std::this_thread::sleep_for(1000ms);
    return "sequence_jump " + std::to_string(count(BadInput::kSequenceJump)) + ", stale " +
           std::to_string(count(BadInput::kStaleFrame));
  });
  run("100 connections of random bytes", [&] {
    std::mt19937 rng(13);
    std::vector<std::unique_ptr<Client>> clients;
    for (int i = 0; i < 100; ++i) {
      clients.push_back(std::make_unique<Client>(io_, port()));
      std::string junk(512, '\0');
      for (char& c : junk) c = static_cast<char>(rng());
      clients.back()->send_bytes(junk);
    }
    std::this_thread::sleep_for(2000ms);
    return "open now " + std::to_string(server_->session_count()) + " of 102";
  });
  run("40 idle metrics connections + a scrape", [&] {
    std::vector<std::unique_ptr<tcp::socket>> idle;
    for (int i = 0; i < 40; ++i) {
      auto s = std::make_unique<tcp::socket>(io_);
      s->connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), server_->metrics_port()));
      idle.push_back(std::move(s));
    }
    std::this_thread::sleep_for(200ms);
    const bool ok = http_get(io_, server_->metrics_port()).find("200 OK") != std::string::npos;
    return std::string(ok ? "scrape answered" : "SCRAPE FAILED") + ", evicted " +
           std::to_string(count(BadInput::kMetricsEvicted));
  });
  run("register_rig of files outside the rig directory", [&] {
    Client c(io_, port());
    if (!c.hello()) return std::string("no hello");
    int not_found = 0;
    for (const char* path : {"/etc/shadow", "/proc/self/environ", "../../secret", "/dev/zero"}) {
      not_found += register_path(c, "evil", path).status() == v1::STATUS_CODE_NOT_FOUND;
    }
    return std::to_string(not_found) + " of 4 NOT_FOUND";
  });

  is_running.store(false);
  source.join();
  reader.join();
  std::cout << "| attack | good frames (received/sent) | max gap | RSS before/after KiB | fds "
               "after | worst control ms | outcome |\n|---|---|---|---|---|---|---|\n";
  for (const Row& r : rows) {
    std::cout << "| " << r.attack << " | " << r.got << "/" << r.sent << " | " << r.max_gap << " | "
              << r.rss_before << "/" << r.rss_after << " | " << r.fds_after << " | "
              << static_cast<long>(r.control_ms) << " | " << r.outcome << " |\n";
  }
  for (const Row& r : rows) {
    EXPECT_GE(r.got * 10, r.sent * 9) << r.attack;
    EXPECT_LE(r.max_gap, 50u) << r.attack;
    EXPECT_LT(r.control_ms, 1000.0) << r.attack;
  }
  EXPECT_LT(held_kib() - held_start, 200 * 1024) << "RSS " << rss_start << " -> " << rss_kib();
}

// ---------------------------------------------------------------------------------------
// The pure pieces

TEST(SequenceTracker, AJumpIsDroppedWithoutMovingTheHighest) {
  wire::SequenceTracker tracker;
  for (std::uint64_t s = 100; s < 110; ++s) tracker.observe(s);
  EXPECT_EQ(tracker.observe(std::uint64_t{1} << 63).kind, wire::SequenceClass::kJump);
  EXPECT_FALSE(wire::SequenceEvent{wire::SequenceClass::kJump}.is_newest());
  EXPECT_EQ(tracker.highest(), 109u);
  EXPECT_EQ(tracker.observe(110).kind, wire::SequenceClass::kInOrder);
  EXPECT_EQ(tracker.counters().jumps, 1u);
  // Far below, not near zero: a jump too.
  for (std::uint64_t s = 111; s < 200000; s += 1) tracker.observe(s);
  EXPECT_EQ(tracker.observe(1000).kind, wire::SequenceClass::kJump);
  EXPECT_EQ(tracker.observe(200000).kind, wire::SequenceClass::kInOrder);
}

TEST(SequenceTracker, AJumpConfirmedByItsSuccessorIsARestart) {
  wire::SequenceTracker tracker;
  for (std::uint64_t s = 100; s < 110; ++s) tracker.observe(s);
  const std::uint64_t far = 10'000'000;
  EXPECT_EQ(tracker.observe(far).kind, wire::SequenceClass::kJump);
  const wire::SequenceEvent confirmed = tracker.observe(far + 1);
  EXPECT_EQ(confirmed.kind, wire::SequenceClass::kRestart);
  EXPECT_TRUE(confirmed.is_newest());
  EXPECT_EQ(tracker.highest(), far + 1);
  EXPECT_EQ(tracker.observe(far + 2).kind, wire::SequenceClass::kInOrder);
  // A jump interrupted by an ordinary number is not confirmed later.
  EXPECT_EQ(tracker.observe(5 * far).kind, wire::SequenceClass::kJump);
  EXPECT_EQ(tracker.observe(far + 3).kind, wire::SequenceClass::kInOrder);
  EXPECT_EQ(tracker.observe(5 * far + 1).kind, wire::SequenceClass::kJump);
  // A restart near zero is still one.
  EXPECT_EQ(tracker.observe(0).kind, wire::SequenceClass::kRestart);
}

TEST(UploadPrefix, TellsAnUploadFromAnythingElse) {
  using facerelay::server::upload_prefix;
  using facerelay::server::UploadPrefix;
  v1::Envelope upload;
  upload.mutable_request()->set_request_id(77);
  upload.mutable_request()->mutable_register_rig()->set_name("target_a");
  upload.mutable_request()->mutable_register_rig()->mutable_upload()->set_rig_file(
      std::string(100000, 'r'));
  const std::string bytes = upload.SerializeAsString();
  EXPECT_EQ(upload_prefix(bytes), UploadPrefix::kUpload);
  EXPECT_EQ(upload_prefix(bytes.substr(0, 40)), UploadPrefix::kUpload);
  for (std::size_t n = 0; n < 17; ++n)
    EXPECT_EQ(upload_prefix(bytes.substr(0, n)), UploadPrefix::kNeedMore) << n;
  v1::Envelope path;
  path.mutable_request()->mutable_register_rig()->set_name("target_a");
  path.mutable_request()->mutable_register_rig()->set_rig_path(std::string(100000, 'p'));
  EXPECT_EQ(upload_prefix(path.SerializeAsString()), UploadPrefix::kNotUpload);
  v1::Envelope hello;
  hello.mutable_hello()->set_client_name(std::string(100000, 'h'));
  EXPECT_EQ(upload_prefix(hello.SerializeAsString()), UploadPrefix::kNotUpload);
  v1::Envelope long_name = upload;
  long_name.mutable_request()->mutable_register_rig()->set_name(std::string(5000, 'n'));
  EXPECT_EQ(upload_prefix(long_name.SerializeAsString()), UploadPrefix::kNotUpload);
  EXPECT_EQ(upload_prefix(std::string(20, '\xff')), UploadPrefix::kNotUpload);
}

TEST(HardeningOptions, EveryLimitHasAFlagAndAKey) {
  const auto parsed = facerelay::server::parse_command_line(
      {"--max-connections",         "9",    "--max-message-size",     "4096",
       "--max-upload-size",         "8192", "--max-buffered-bytes",   "65536",
       "--max-reply-bytes",         "2048", "--handshake-timeout-ms", "100",
       "--message-timeout-ms",      "200",  "--idle-timeout-ms",      "300",
       "--control-token-file",      "tok",  "--rig-directory",        "rigs",
       "--max-rig-file-size",       "1000", "--marker-range-factor",  "5",
       "--max-marker-coordinate-m", "50",   "--max-sequence-jump",    "1000"});
  const ServerOptions& o = parsed.options;
  EXPECT_EQ(o.max_connections, 9u);
  EXPECT_EQ(o.max_message_size, 4096u);
  EXPECT_EQ(o.max_upload_size, 8192u);
  EXPECT_EQ(o.max_buffered_bytes, 65536u);
  EXPECT_EQ(o.max_reply_bytes, 2048u);
  EXPECT_EQ(o.handshake_timeout, 100ms);
  EXPECT_EQ(o.message_timeout, 200ms);
  EXPECT_EQ(o.idle_timeout, 300ms);
  EXPECT_EQ(o.control_token_file, fs::path("tok"));
  EXPECT_EQ(o.rig_directory, fs::path("rigs"));
  EXPECT_EQ(o.max_rig_file_size, 1000u);
  EXPECT_EQ(o.marker_range_factor, 5u);
  EXPECT_EQ(o.max_marker_coordinate_m, 50u);
  EXPECT_EQ(o.max_sequence_jump, 1000u);
  EXPECT_THROW(facerelay::server::parse_command_line({"--max-connections", "0"}),
               facerelay::server::OptionsError);
  const ServerOptions defaults = ServerOptions::defaults();
  EXPECT_EQ(defaults.max_connections, 256u);
  EXPECT_EQ(defaults.max_message_size, 1u << 20);
  EXPECT_TRUE(defaults.rig_directory.empty());
  // The Live Link Face port's limits (live_link_face_listener.h).
  const ServerOptions llf =
      facerelay::server::parse_command_line(
          {"--live-link-face-max-devices", "4", "--live-link-face-timeout-ms", "700"})
          .options;
  EXPECT_EQ(llf.live_link_face_max_devices, 4u);
  EXPECT_EQ(llf.live_link_face_timeout, 700ms);
  EXPECT_EQ(defaults.live_link_face_max_devices, 8u);
}

}  // namespace
