#pragma once
// The daemon under test for the WebSocket, viewer and marker-forwarding tests: the real
// Server in-process on 127.0.0.1 with ephemeral ports, the TestRemapStage double as rig,
// a blocking TCP client of the Envelope stream and a blocking WebSocket client (Beast) of
// `/ws`. Every wait is bounded.

#include <poll.h>

#include <array>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>
#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/framing.h"
#include "proto/wire/marker_packing.h"
#include "server/daemon.h"
#include "server/options.h"
#include "test_data.h"
#include "tests/eventually.h"
#include "tests/server/test_remap_stage.h"

namespace facerelay::test {

namespace fixture {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = boost::beast::websocket;
using boost::asio::ip::tcp;
using boost::asio::ip::udp;
using namespace std::chrono_literals;

inline constexpr std::uint32_t kSourceId = 7;
inline constexpr std::size_t kVertexCount = 2000;
inline const std::vector<std::string> kRigMarkers = {"a", "b", "c", "d"};
inline const std::vector<std::string> kSourceMarkers = {"d", "c", "b", "a", "e"};
inline constexpr auto kTimeout = std::chrono::milliseconds(5000);

inline v1::Envelope hello_envelope(const std::string& name) {
  v1::Envelope envelope;
  envelope.mutable_hello()->set_protocol_version(wire::kProtocolVersion);
  envelope.mutable_hello()->set_client_name(name);
  return envelope;
}

/// The requests both test clients make, over their own `send` and `receive` (CRTP).
template <class Client>
class Conversation {
 public:
  /// Sends `request` with the next request id; its reply (envelopes before it skipped).
  v1::Reply request(v1::Request request) {
    request.set_request_id(++next_request_id_);
    v1::Envelope envelope;
    *envelope.mutable_request() = request;
    client().send(envelope);
    for (int skipped = 0; skipped < 1000; ++skipped) {
      const std::optional<v1::Envelope> answer = client().receive(kTimeout);
      if (!answer) break;
      if (answer->has_reply()) return answer->reply();
    }
    ADD_FAILURE() << "no reply to request " << request.request_id();
    return v1::Reply();
  }

  /// Sends a Hello; true when a Welcome answers it.
  bool hello(const std::string& name) {
    client().send(hello_envelope(name));
    const std::optional<v1::Envelope> welcome = client().receive(kTimeout);
    return welcome && welcome->has_welcome();
  }

 private:
  Client& client() { return static_cast<Client&>(*this); }
  std::uint64_t next_request_id_ = 0;
};

/// A blocking client of the TCP Envelope stream; reads wait at most a timeout.
class TcpClient : public Conversation<TcpClient> {
 public:
  TcpClient(asio::io_context& io, std::uint16_t port) : socket_(io) {
    socket_.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
  }

  void send(const v1::Envelope& envelope) {
    std::string bytes;
    wire::append_delimited(envelope, bytes);
    asio::write(socket_, asio::buffer(bytes));
  }
  /// Sends bytes as they are (delimited envelopes written by hand, or garbage).
  void send_bytes(const std::string& bytes) { asio::write(socket_, asio::buffer(bytes)); }

  /// The next envelope's serialized bytes, or nothing within `timeout`.
  std::optional<std::string> receive_bytes(std::chrono::milliseconds timeout = kTimeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      const wire::DecodeResult result = decoder_.next();
      if (result.status == wire::DecodeStatus::kMessage) return std::string(result.message);
      if (result.status == wire::DecodeStatus::kFailed) return std::nullopt;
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

  std::optional<v1::Envelope> receive(std::chrono::milliseconds timeout = kTimeout) {
    const std::optional<std::string> bytes = receive_bytes(timeout);
    v1::Envelope envelope;
    if (!bytes || !envelope.ParseFromString(*bytes)) return std::nullopt;
    return envelope;
  }

 private:
  tcp::socket socket_;
  wire::DelimitedDecoder decoder_;
  std::vector<char> buffer_ = std::vector<char>(256 * 1024);
};

/// A blocking WebSocket client of `/ws` (Beast), its own io_context for timed reads.
class WsClient : public Conversation<WsClient> {
 public:
  /// Connects and upgrades; `origin` empty sends no Origin header. `receive_buffer` > 0
  /// shrinks the socket's receive buffer (a client that does not read fills it soon).
  explicit WsClient(std::uint16_t port, std::string origin = {}, int receive_buffer = 0) {
    tcp::socket& socket = beast::get_lowest_layer(ws_).socket();
    socket.open(tcp::v4());
    if (receive_buffer > 0) {
      socket.set_option(asio::socket_base::receive_buffer_size(receive_buffer));
    }
    socket.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    ws_.set_option(websocket::stream_base::decorator([origin](websocket::request_type& request) {
      if (!origin.empty()) request.set(beast::http::field::origin, origin);
    }));
    ws_.binary(true);
    ws_.handshake("127.0.0.1:" + std::to_string(port), "/ws", ec_);
  }

  /// True when the upgrade was accepted.
  bool is_open() const { return !ec_; }

  void send(const v1::Envelope& envelope) { send_binary(envelope.SerializeAsString()); }
  void send_binary(const std::string& bytes) {
    ws_.binary(true);
    ws_.write(asio::buffer(bytes), ec_);
  }
  /// Sends `bytes` as one more frame of a binary message left unfinished; false once
  /// the connection is gone.
  bool send_part(const std::string& bytes) {
    ws_.binary(true);
    ws_.write_some(false, asio::buffer(bytes), ec_);
    return !ec_;
  }
  void send_text(const std::string& text) {
    ws_.text(true);
    ws_.write(asio::buffer(text), ec_);
    ws_.binary(true);
  }

  /// The next binary message, or nothing when none came within `timeout` or the
  /// connection closed (then `is_closed()`).
  std::optional<std::string> receive_bytes(std::chrono::milliseconds timeout = kTimeout) {
    if (is_closed_) return std::nullopt;
    buffer_.clear();
    bool is_done = false;
    boost::system::error_code read_error;
    ws_.async_read(buffer_, [&](boost::system::error_code ec, std::size_t) {
      read_error = ec;
      is_done = true;
    });
    io_.restart();
    io_.run_for(timeout);
    if (!is_done) {  // timed out: the stream cannot read again after a cancel
      beast::get_lowest_layer(ws_).socket().cancel();
      io_.restart();
      io_.run();
      is_closed_ = true;
      return std::nullopt;
    }
    if (read_error) {
      is_closed_ = true;
      has_peer_closed_ = true;
      return std::nullopt;
    }
    EXPECT_TRUE(ws_.got_binary());
    return beast::buffers_to_string(buffer_.data());
  }

  std::optional<v1::Envelope> receive(std::chrono::milliseconds timeout = kTimeout) {
    const std::optional<std::string> bytes = receive_bytes(timeout);
    v1::Envelope envelope;
    if (!bytes) return std::nullopt;
    EXPECT_TRUE(envelope.ParseFromString(*bytes)) << "a message that is no Envelope";
    return envelope;
  }

  /// True when the daemon closed the connection within `timeout` (messages before the
  /// close are skipped).
  bool is_closed_by_peer(std::chrono::milliseconds timeout = kTimeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (!is_closed_ && std::chrono::steady_clock::now() < deadline) {
      (void)receive_bytes(std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now()));
    }
    return has_peer_closed_;
  }

 private:
  asio::io_context io_;
  websocket::stream<beast::tcp_stream> ws_{io_};
  beast::flat_buffer buffer_;
  boost::system::error_code ec_;
  bool is_closed_ = false;
  bool has_peer_closed_ = false;
};

/// One HTTP/1.1 request on a new connection; the whole response (status line on).
inline std::string http_exchange(std::uint16_t port, const std::string& request) {
  asio::io_context io;
  tcp::socket socket(io);
  socket.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
  asio::write(socket, asio::buffer(request));
  std::string response;
  std::array<char, 4096> chunk{};
  boost::system::error_code ec;
  for (;;) {
    pollfd fd{socket.native_handle(), POLLIN, 0};
    if (::poll(&fd, 1, static_cast<int>(kTimeout.count())) <= 0) break;
    const std::size_t n = socket.read_some(asio::buffer(chunk), ec);
    if (ec) break;
    response.append(chunk.data(), n);
  }
  return response;
}

inline std::string http_request(std::uint16_t port, const std::string& method,
                                const std::string& target) {
  std::string request = method;
  request.append(" ").append(target).append(
      " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n");
  return http_exchange(port, request);
}

using test::eventually;

inline v1::StreamDescription description(std::uint32_t revision = 1) {
  v1::StreamDescription d;
  d.set_source_id(kSourceId);
  d.set_revision(revision);
  d.set_source_name("test-source");
  for (const std::string& name : kSourceMarkers) d.add_marker_names(name);
  d.set_unit(v1::LENGTH_UNIT_CENTIMETER);
  d.set_frame_rate_hz(120.0);
  return d;
}

/// Frame `sequence`: marker m at (3m + axis - 4) + k along every axis, exact in float.
inline v1::MarkerFrame frame(std::uint64_t sequence, std::uint64_t k, std::uint32_t revision = 1) {
  std::vector<float> positions(3 * kSourceMarkers.size());
  for (std::size_t m = 0; m < kSourceMarkers.size(); ++m) {
    for (std::size_t a = 0; a < 3; ++a) {
      positions[3 * m + a] = static_cast<float>(3 * m + a) - 4.0f + static_cast<float>(k);
    }
  }
  v1::MarkerFrame f;
  f.set_source_id(kSourceId);
  f.set_description_revision(revision);
  f.set_sequence(sequence);
  f.set_capture_time_ns(1000 + sequence);
  wire::pack_markers(positions, f);
  return f;
}

}  // namespace fixture

/// The daemon on ephemeral loopback ports with one test rig file in its rig directory.
class DaemonFixture : public ::testing::Test {
 protected:
  /// Adjusts the options before the server starts.
  virtual void configure(server::ServerOptions&) {}
  /// The rig loader: the TestRemapStage double unless a suite needs core's.
  virtual server::RemapStageFactory factory() const { return load_test_rig; }

  void SetUp() override {
    spdlog::set_level(spdlog::level::err);
    rig_path_ = scratch_dir(scratch_name()) / "rig.txt";
    std::ofstream rig(rig_path_);
    rig << "vertices " << fixture::kVertexCount << "\nmarkers";
    for (const std::string& m : fixture::kRigMarkers) rig << ' ' << m;
    rig << '\n';
    rig.close();
    server::ServerOptions options = server::ServerOptions::defaults();
    options.marker_filter = server::MarkerFilter::none;  // exact values (ingest_test: the filter)
    options.udp_port = 0;
    options.tcp_port = 0;
    options.metrics_port = 0;
    options.worker_threads = 2;
    options.rig_directory = rig_path_.parent_path();
    configure(options);
    server_ = std::make_unique<server::Server>(options, factory());
    stopped_ = std::async(std::launch::async, [s = server_.get()] { s->run(); });
    udp_.open(fixture::udp::v4());
    udp_target_ =
        fixture::udp::endpoint(fixture::asio::ip::make_address("127.0.0.1"), server_->udp_port());
  }

  void TearDown() override {
    server_->stop();
    if (stopped_.wait_for(std::chrono::seconds(10)) != std::future_status::ready) {
      ADD_FAILURE() << "the server did not stop within 10 s";
      (void)server_.release();
      std::abort();
    }
    stopped_.get();
    server_.reset();
  }

  virtual std::string scratch_name() const { return "facerelay_daemon_fixture"; }

  void send_udp(const v1::MarkerFrame& f) {
    v1::Datagram d;
    *d.mutable_marker_frame() = f;
    const std::string bytes = d.SerializeAsString();
    udp_.send_to(fixture::asio::buffer(bytes), udp_target_);
  }
  void send_udp(const v1::StreamDescription& description) {
    v1::Datagram d;
    *d.mutable_stream_description() = description;
    const std::string bytes = d.SerializeAsString();
    udp_.send_to(fixture::asio::buffer(bytes), udp_target_);
  }

  std::uint64_t frames_received() {
    const v1::GetStatsResult stats = server_->stats();
    for (const v1::SourceStats& s : stats.sources()) {
      if (s.source_id() == fixture::kSourceId) return s.frames_received();
    }
    return 0;
  }

  /// Registers the rig, binds the source, describes it and calibrates on frame 1.
  std::uint32_t set_up_rig(fixture::TcpClient& control) {
    v1::Request request;
    request.mutable_register_rig()->set_name("target_a");
    request.mutable_register_rig()->set_rig_path(rig_path_.string());
    const v1::Reply registered = control.request(request);
    EXPECT_EQ(registered.status(), v1::STATUS_CODE_OK) << registered.message();
    const std::uint32_t rig_id = registered.register_rig().rig_id();
    request.Clear();
    request.mutable_bind_source()->set_source_id(fixture::kSourceId);
    request.mutable_bind_source()->add_rig_ids(rig_id);
    EXPECT_EQ(control.request(request).status(), v1::STATUS_CODE_OK);
    send_udp(fixture::description());
    send_udp(fixture::frame(1, 0));
    EXPECT_TRUE(fixture::eventually([&] { return frames_received() >= 1; }));
    request.Clear();
    request.mutable_calibrate_actor()->set_source_id(fixture::kSourceId);
    request.mutable_calibrate_actor()->mutable_current_frame();
    const v1::Reply calibrated = control.request(request);
    EXPECT_EQ(calibrated.status(), v1::STATUS_CODE_OK) << calibrated.message();
    return rig_id;
  }

  static v1::Request subscribe_request(std::uint32_t rig_id) {
    v1::Request request;
    request.mutable_subscribe()->add_rig_ids(rig_id);
    request.mutable_subscribe()->set_encoding(v1::VERTEX_ENCODING_FLOAT32);
    return request;
  }

  std::filesystem::path rig_path_;
  std::unique_ptr<server::Server> server_;
  std::future<void> stopped_;
  fixture::asio::io_context io_;
  fixture::udp::socket udp_{io_};
  fixture::udp::endpoint udp_target_;
};

}  // namespace facerelay::test
