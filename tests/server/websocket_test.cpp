// The WebSocket transport (`GET /ws` on the HTTP port, server/websocket_session.h): the
// same protocol as TCP, its bad input counted and dropped without touching the good
// subscribers, the Origin rule, the cap of its own.

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "server/websocket_origin.h"
#include "tests/server/daemon_fixture.h"

namespace {

namespace v1 = facerelay::v1;
using facerelay::server::BadInput;
using facerelay::server::is_allowed_origin;
using namespace facerelay::test::fixture;

class WebSocketTest : public facerelay::test::DaemonFixture {
 protected:
  void configure(facerelay::server::ServerOptions& options) override {
    options.message_timeout = std::chrono::milliseconds(500);  // a stalled write ends soon
    options.handshake_timeout = std::chrono::milliseconds(2000);
    options.max_websocket_connections = 4;
  }
  std::string scratch_name() const override { return "facerelay_websocket_test"; }
  std::uint16_t http_port() const { return server_->metrics_port(); }

  // The HTTP answer to a WebSocket upgrade with `origin` (empty: none), status line on.
  std::string upgrade_answer(const std::string& origin) const {
    return http_exchange(
        http_port(), "GET /ws HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(http_port()) +
                         "\r\nUpgrade: websocket\r\nConnection: Upgrade, close\r\n"
                         "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                         "Sec-WebSocket-Version: 13\r\n" +
                         (origin.empty() ? std::string() : "Origin: " + origin + "\r\n") + "\r\n");
  }
};

TEST(WebSocketOrigin, OwnOriginAndNoOriginOnly) {
  EXPECT_TRUE(is_allowed_origin("", "127.0.0.1:7402"));
  EXPECT_TRUE(is_allowed_origin("http://127.0.0.1:7402", "127.0.0.1:7402"));
  EXPECT_TRUE(is_allowed_origin("HTTP://LOCALHOST:7402", "localhost:7402"));
  EXPECT_TRUE(is_allowed_origin("https://[::1]:7402", "[::1]:7402"));
  EXPECT_TRUE(is_allowed_origin("http://192.168.1.20:7402", "192.168.1.20:7402"));
  EXPECT_FALSE(is_allowed_origin("http://evil.example", "127.0.0.1:7402"));
  EXPECT_FALSE(is_allowed_origin("http://127.0.0.1:8080", "127.0.0.1:7402"));
  EXPECT_FALSE(is_allowed_origin("null", "127.0.0.1:7402"));
  EXPECT_FALSE(is_allowed_origin("file://", "127.0.0.1:7402"));
  EXPECT_FALSE(is_allowed_origin("http://127.0.0.1:7402/path", "127.0.0.1:7402"));
  // DNS rebinding: both headers name the attacker's host.
  EXPECT_FALSE(is_allowed_origin("http://evil.example:7402", "evil.example:7402"));
  EXPECT_FALSE(is_allowed_origin("http://127.0.0.1:7402", ""));
}

TEST_F(WebSocketTest, HelloListRigsSubscribeAndFramesIdenticalToTcp) {
  TcpClient control(io_, server_->tcp_port());
  ASSERT_TRUE(control.hello("control"));
  const std::uint32_t rig_id = set_up_rig(control);

  WsClient viewer(http_port());
  ASSERT_TRUE(viewer.is_open());
  viewer.send(hello_envelope("ws-viewer"));
  const std::optional<v1::Envelope> welcome = viewer.receive();
  ASSERT_TRUE(welcome && welcome->has_welcome());
  EXPECT_EQ(welcome->welcome().protocol_version(), facerelay::wire::kProtocolVersion);
  EXPECT_EQ(welcome->welcome().server_name(), "facerelayd");

  v1::Request list;
  list.mutable_list_rigs();
  const v1::Reply listed = viewer.request(list);
  EXPECT_EQ(listed.request_id(), 1u);
  ASSERT_EQ(listed.status(), v1::STATUS_CODE_OK) << listed.message();
  ASSERT_EQ(listed.list_rigs().rigs_size(), 1);
  EXPECT_EQ(listed.list_rigs().rigs(0).rig_id(), rig_id);
  EXPECT_EQ(listed.list_rigs().rigs(0).name(), "target_a");

  ASSERT_EQ(viewer.request(subscribe_request(rig_id)).status(), v1::STATUS_CODE_OK);
  TcpClient tcp(io_, server_->tcp_port());
  ASSERT_TRUE(tcp.hello("tcp-subscriber"));
  ASSERT_EQ(tcp.request(subscribe_request(rig_id)).status(), v1::STATUS_CODE_OK);

  constexpr std::uint64_t kFrames = 30;
  for (std::uint64_t k = 1; k <= kFrames; ++k) {
    send_udp(frame(k + 1, k));
    const std::optional<std::string> over_ws = viewer.receive_bytes();
    const std::optional<std::string> over_tcp = tcp.receive_bytes();
    ASSERT_TRUE(over_ws && over_tcp) << "frame " << k;
    v1::Envelope envelope;
    ASSERT_TRUE(envelope.ParseFromString(*over_ws));
    ASSERT_TRUE(envelope.has_vertex_frame()) << "frame " << k;
    EXPECT_EQ(envelope.vertex_frame().source_sequence(), k + 1);
    EXPECT_EQ(envelope.vertex_frame().vertex_count(), kVertexCount);
    EXPECT_EQ(*over_ws, *over_tcp) << "frame " << k << ": the transports' bytes differ";
  }
  EXPECT_EQ(server_->websocket_count(), 1u);
}

TEST_F(WebSocketTest, BadInputIsCountedAndDroppedWhileGoodSubscribersKeepEveryFrame) {
  TcpClient control(io_, server_->tcp_port());
  ASSERT_TRUE(control.hello("control"));
  const std::uint32_t rig_id = set_up_rig(control);
  TcpClient tcp(io_, server_->tcp_port());
  ASSERT_TRUE(tcp.hello("tcp-subscriber"));
  ASSERT_EQ(tcp.request(subscribe_request(rig_id)).status(), v1::STATUS_CODE_OK);
  WsClient good(http_port());
  ASSERT_TRUE(good.hello("ws-subscriber"));
  ASSERT_EQ(good.request(subscribe_request(rig_id)).status(), v1::STATUS_CODE_OK);

  // A subscriber that never reads, with a small receive buffer.
  WsClient stalled(http_port(), {}, 4096);
  ASSERT_TRUE(stalled.hello("never-reads"));
  ASSERT_EQ(stalled.request(subscribe_request(rig_id)).status(), v1::STATUS_CODE_OK);

  std::uint64_t k = 0;
  const auto both_get_one = [&] {
    ++k;
    send_udp(frame(k + 1, k));
    const std::optional<v1::Envelope> a = good.receive();
    const std::optional<v1::Envelope> b = tcp.receive();
    EXPECT_TRUE(a && a->has_vertex_frame() && a->vertex_frame().source_sequence() == k + 1)
        << "ws frame " << k;
    EXPECT_TRUE(b && b->has_vertex_frame() && b->vertex_frame().source_sequence() == k + 1)
        << "tcp frame " << k;
    return a && b;
  };

  WsClient text(http_port());
  ASSERT_TRUE(text.is_open());
  text.send_text("{\"hello\": {}}");
  EXPECT_TRUE(text.is_closed_by_peer());
  ASSERT_TRUE(both_get_one());

  WsClient garbage(http_port());
  ASSERT_TRUE(garbage.hello("garbage"));
  garbage.send_binary(std::string("\xff\xff\xff\xff not an envelope", 21));
  EXPECT_TRUE(garbage.is_closed_by_peer());
  ASSERT_TRUE(both_get_one());

  WsClient oversized(http_port());
  ASSERT_TRUE(oversized.hello("oversized"));
  // A marker frame over max_message_size (1 MiB), from a peer allowed to control: no upload.
  v1::Envelope big;
  big.mutable_marker_frame()->set_source_id(kSourceId);
  big.mutable_marker_frame()->set_positions(std::string((1u << 20) + 16, 'x'));
  oversized.send(big);
  EXPECT_TRUE(oversized.is_closed_by_peer());
  ASSERT_TRUE(both_get_one());

  EXPECT_TRUE(eventually([&] { return server_->bad_input_count(BadInput::kTextMessage) == 1; }));
  EXPECT_EQ(server_->bad_input_count(BadInput::kMalformedEnvelope), 1u);
  EXPECT_EQ(server_->bad_input_count(BadInput::kMessageTooLarge), 1u);

  // The stalled subscriber's socket fills; its write stalls past message_timeout and the
  // daemon closes it, while the others get every frame.
  // Bounded: at most 4000 frames, 2 ms apart (8 s against a 0.5 s message timeout).
  for (int i = 0; i < 4000 && server_->bad_input_count(BadInput::kWriteTimeout) == 0; ++i) {
    ASSERT_TRUE(both_get_one());
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(server_->bad_input_count(BadInput::kWriteTimeout), 1u);
  ASSERT_TRUE(both_get_one());
  EXPECT_TRUE(eventually([&] { return server_->websocket_count() == 1; }));

  const v1::GetStatsResult stats = server_->stats();
  for (const v1::SubscriberStats& s : stats.subscribers()) {
    if (s.client_name() == "tcp-subscriber" || s.client_name() == "ws-subscriber") {
      EXPECT_EQ(s.frames_dropped(), 0u) << s.client_name();
    }
  }
}

// A message still arriving when message_timeout closes its connection. The daemon's read
// of it is running then, and Beast resumes it after the close with bytes it had already
// received, copying them into the buffers it took from the session's message buffer: the
// close used to free that buffer at once, and ThreadSanitizer saw the write into freed
// memory (SEGV) in BadInputIsCountedAndDroppedWhileGoodSubscribersKeepEveryFrame. Here 16
// clients each stream a message in 1 KiB frames 2 ms apart (bounded: 1000 frames, under
// max_message_size) until their 500 ms timeout closes them, which makes a close between a
// read's completion and its handler likely, not certain: the test catches the fault often,
// not always.
class SlowMessageTest : public WebSocketTest {
 protected:
  void configure(facerelay::server::ServerOptions& options) override {
    WebSocketTest::configure(options);
    options.max_websocket_connections = 32;
  }
};

TEST_F(SlowMessageTest, AMessageStillArrivingWhenItTimesOutIsClosedSafely) {
  constexpr std::size_t kClients = 16;
  std::vector<std::unique_ptr<WsClient>> clients;
  for (std::size_t i = 0; i < kClients; ++i) {
    clients.push_back(std::make_unique<WsClient>(http_port()));
    ASSERT_TRUE(clients.back()->hello("slow-" + std::to_string(i)));
  }
  const std::string frame_bytes(1024, 'x');
  std::vector<bool> is_sending(kClients, true);
  std::size_t sending = kClients;
  for (int round = 0; round < 1000 && sending > 0; ++round) {
    for (std::size_t i = 0; i < kClients; ++i) {
      if (is_sending[i] && !clients[i]->send_part(frame_bytes)) {
        is_sending[i] = false;
        --sending;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(sending, 0u) << "the daemon did not close every slow message";
  EXPECT_TRUE(
      eventually([&] { return server_->bad_input_count(BadInput::kMessageTimeout) == kClients; }));
  EXPECT_TRUE(eventually([&] { return server_->websocket_count() == 0; }));
  EXPECT_EQ(server_->buffered_bytes(), 0u);
  WsClient after(http_port());
  EXPECT_TRUE(after.hello("after"));
}

TEST_F(WebSocketTest, AnotherOriginIsRefusedAndItsOwnAccepted) {
  WsClient foreign(http_port(), "http://evil.example");
  EXPECT_FALSE(foreign.is_open());
  EXPECT_EQ(server_->bad_input_count(BadInput::kOriginRefused), 1u);
  EXPECT_EQ(upgrade_answer("http://evil.example").rfind("HTTP/1.1 403", 0), 0u);
  EXPECT_EQ(server_->bad_input_count(BadInput::kOriginRefused), 2u);

  WsClient rebinding(http_port(), "http://127.0.0.1:1");
  EXPECT_FALSE(rebinding.is_open());
  EXPECT_EQ(server_->bad_input_count(BadInput::kOriginRefused), 3u);

  WsClient own(http_port(), "http://127.0.0.1:" + std::to_string(http_port()));
  ASSERT_TRUE(own.is_open());
  EXPECT_TRUE(own.hello("same-origin page"));
  EXPECT_EQ(server_->bad_input_count(BadInput::kOriginRefused), 3u);
}

TEST_F(WebSocketTest, TheWebSocketCapIsItsOwnAndScrapesStillAnswer) {
  std::vector<std::unique_ptr<WsClient>> open;
  for (int i = 0; i < 4; ++i) {
    open.push_back(std::make_unique<WsClient>(http_port()));
    ASSERT_TRUE(open.back()->hello("viewer " + std::to_string(i)));
  }
  WsClient fifth(http_port());
  EXPECT_FALSE(fifth.is_open());
  EXPECT_EQ(server_->bad_input_count(BadInput::kConnectionLimit), 1u);
  EXPECT_EQ(upgrade_answer("").rfind("HTTP/1.1 503", 0), 0u);
  EXPECT_EQ(server_->bad_input_count(BadInput::kConnectionLimit), 2u);
  EXPECT_EQ(http_request(http_port(), "GET", "/metrics").rfind("HTTP/1.1 200", 0), 0u);
  EXPECT_EQ(http_request(http_port(), "GET", "/ws").rfind("HTTP/1.1 426", 0), 0u);
  open.pop_back();
  EXPECT_TRUE(eventually([&] { return server_->websocket_count() == 3; }));
  WsClient again(http_port());
  EXPECT_TRUE(again.hello("viewer again"));
}

TEST_F(WebSocketTest, RequestsBeforeHelloAreRefusedAndTheHandshakeTimesOut) {
  WsClient early(http_port());
  v1::Request list;
  list.mutable_list_rigs();
  const v1::Reply refused = early.request(list);
  EXPECT_EQ(refused.status(), v1::STATUS_CODE_FAILED_PRECONDITION);
  EXPECT_TRUE(early.is_closed_by_peer(std::chrono::milliseconds(8000)));
  EXPECT_EQ(server_->bad_input_count(BadInput::kHandshakeTimeout), 1u);
}

}  // namespace
