// Flow control of a subscription (SubscribeRequest.frames_in_flight, FrameAck): at most N
// frames of a rig on the way unacknowledged, the newest waiting in the daemon, a newer one
// superseding it (counted apart from drops), acknowledgements clamped, stray ones counted.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "server/frame_credits.h"
#include "tests/server/daemon_fixture.h"

namespace {

namespace v1 = facerelay::v1;
using facerelay::server::BadInput;
using facerelay::server::FrameCredits;
using namespace facerelay::test::fixture;

TEST(FrameCredits, BlocksAtTheLimitAndAcknowledgementsGiveCreditBack) {
  FrameCredits credits;
  EXPECT_FALSE(credits.is_controlled(7));
  EXPECT_FALSE(credits.is_blocked(7));
  credits.on_sent(7);  // no limit: nothing counted
  EXPECT_EQ(credits.outstanding(7), 0u);
  EXPECT_FALSE(credits.acknowledge(7, 1));

  credits.set_limit(7, 2);
  EXPECT_TRUE(credits.is_controlled(7));
  credits.on_sent(7);
  EXPECT_FALSE(credits.is_blocked(7));
  credits.on_sent(7);
  EXPECT_TRUE(credits.is_blocked(7));
  EXPECT_FALSE(credits.is_blocked(8));
  EXPECT_TRUE(credits.acknowledge(7, 1));
  EXPECT_FALSE(credits.is_blocked(7));
  EXPECT_EQ(credits.outstanding(7), 1u);
  // More than outstanding is clamped: the limit still holds afterwards.
  EXPECT_TRUE(credits.acknowledge(7, 1000));
  EXPECT_EQ(credits.outstanding(7), 0u);
  credits.on_sent(7);
  credits.on_sent(7);
  EXPECT_TRUE(credits.is_blocked(7));

  // A new limit starts with none outstanding; 0 removes it; a limit is at most 64.
  credits.set_limit(7, 1);
  EXPECT_FALSE(credits.is_blocked(7));
  credits.set_limit(7, 0);
  EXPECT_FALSE(credits.is_controlled(7));
  credits.set_limit(9, 1000);
  for (std::uint32_t i = 0; i < FrameCredits::kMaxFramesInFlight; ++i) credits.on_sent(9);
  EXPECT_TRUE(credits.is_blocked(9));
  EXPECT_EQ(credits.outstanding(9), FrameCredits::kMaxFramesInFlight);
}

class FlowControlTest : public facerelay::test::DaemonFixture {
 protected:
  std::string scratch_name() const override { return "facerelay_flow_control_test"; }

  static v1::Request flow_controlled(std::uint32_t rig_id, std::uint32_t frames_in_flight) {
    v1::Request request = subscribe_request(rig_id);
    request.mutable_subscribe()->set_frames_in_flight(frames_in_flight);
    return request;
  }

  std::uint64_t frames_applied(std::uint32_t rig_id) {
    const v1::GetStatsResult stats = server_->stats();
    for (const v1::RigStats& r : stats.rigs()) {
      if (r.rig_id() == rig_id) return r.frames_applied() + r.frames_skipped();
    }
    return 0;
  }

  std::uint64_t frames_skipped(std::uint32_t rig_id) {
    const v1::GetStatsResult stats = server_->stats();
    for (const v1::RigStats& r : stats.rigs()) {
      if (r.rig_id() == rig_id) return r.frames_skipped();
    }
    return 0;
  }

  v1::SubscriberStats subscriber(const std::string& name) {
    const v1::GetStatsResult stats = server_->stats();
    for (const v1::SubscriberStats& s : stats.subscribers()) {
      if (s.client_name() == name) return s;
    }
    return {};
  }

  // Sends source frame 2 and returns once the rig has published it (seen by a probe
  // subscriber without flow control), so that every earlier frame is behind us.
  void frame_two_applied(std::uint32_t rig_id) {
    TcpClient probe(io_, server_->tcp_port());
    ASSERT_TRUE(probe.hello("probe"));
    ASSERT_EQ(probe.request(subscribe_request(rig_id)).status(), v1::STATUS_CODE_OK);
    send_udp(frame(2, 2));
    for (;;) {
      const std::optional<v1::Envelope> envelope = probe.receive();
      ASSERT_TRUE(envelope) << "source frame 2 was not published";
      if (envelope->has_vertex_frame() && envelope->vertex_frame().source_sequence() == 2) break;
    }
  }

  // The next vertex frame within `timeout`, skipping nothing else (a subscriber of rigs
  // only gets vertex frames).
  static std::optional<v1::VertexFrame> next_frame(TcpClient& client,
                                                   std::chrono::milliseconds timeout = kTimeout) {
    const std::optional<v1::Envelope> envelope = client.receive(timeout);
    if (!envelope) return std::nullopt;
    EXPECT_TRUE(envelope->has_vertex_frame()) << envelope->DebugString();
    return envelope->vertex_frame();
  }
};

// Frames are paced by what arrives where the count must be exact: a frame that comes
// while the daemon still finishes an earlier write waits, and a newer one may supersede it
// (at most N are outstanding; fewer may be, which is not what is tested here).
TEST_F(FlowControlTest, AtMostNFramesOutstandingAndTheNewestWaits) {
  TcpClient control(io_, server_->tcp_port());
  ASSERT_TRUE(control.hello("control"));
  const std::uint32_t rig_id = set_up_rig(control);
  // Frame 2 applied: the calibration frame is behind us (a late one would be applied after
  // the subscription and use a credit the test does not see).
  frame_two_applied(rig_id);

  TcpClient viewer(io_, server_->tcp_port());
  ASSERT_TRUE(viewer.hello("slow-viewer"));
  const v1::Reply subscribed = viewer.request(flow_controlled(rig_id, 2));
  ASSERT_EQ(subscribed.status(), v1::STATUS_CODE_OK) << subscribed.message();
  EXPECT_NE(subscribed.message().find("at most 2 frame(s) in flight"), std::string::npos)
      << subscribed.message();

  // Two frames, one after the other: both come, and use the two credits.
  const auto send_and_receive = [&](std::uint64_t s) {
    send_udp(frame(s, s));
    const std::optional<v1::VertexFrame> f = next_frame(viewer);
    ASSERT_TRUE(f) << "source frame " << s << " did not come";
    EXPECT_EQ(f->source_sequence(), s);
  };
  send_and_receive(3);
  send_and_receive(4);

  // 18 more, none acknowledged: none comes, the newest waits, the others were superseded.
  constexpr std::uint64_t kLast = 22;
  const std::uint64_t applied = frames_applied(rig_id);
  const std::uint64_t skipped = frames_skipped(rig_id);
  for (std::uint64_t s = 5; s <= kLast; ++s) send_udp(frame(s, s));
  ASSERT_TRUE(eventually([&] { return frames_applied(rig_id) >= applied + 18; }));
  EXPECT_FALSE(next_frame(viewer, std::chrono::milliseconds(300)))
      << "a third frame came before any FrameAck";
  // (A frame counts as sent when its write completes, which may come after the read.)
  EXPECT_TRUE(eventually([&] { return subscriber("slow-viewer").frames_sent() == 2; }));
  // Of the 17 before the newest, those the rig itself skipped (its mailbox is bounded
  // too, and drops the oldest under load) never reached the connection.
  EXPECT_TRUE(eventually([&] {
    return subscriber("slow-viewer").frames_superseded() + (frames_skipped(rig_id) - skipped) == 17;
  })) << server_->stats().DebugString();
  EXPECT_EQ(subscriber("slow-viewer").frames_dropped(), 0u) << "superseded frames are not drops";

  // One acknowledged: the frame that waited comes, and it is the newest.
  v1::Envelope ack;
  ack.mutable_frame_ack()->set_rig_id(rig_id);
  ack.mutable_frame_ack()->set_frame_count(1);
  viewer.send(ack);
  const std::optional<v1::VertexFrame> newest = next_frame(viewer);
  ASSERT_TRUE(newest);
  EXPECT_EQ(newest->source_sequence(), kLast);
  EXPECT_FALSE(next_frame(viewer, std::chrono::milliseconds(300)));

  // An acknowledgement of 1000 frames buys no more than the limit: after it, two frames
  // come and the third waits.
  ack.mutable_frame_ack()->set_frame_count(1000);
  viewer.send(ack);
  // The connection reads in order: once a later request is answered, the ack was handled
  // (the frames below come by UDP, another path, and must not overtake it).
  v1::Request list;
  list.mutable_list_rigs();
  ASSERT_EQ(viewer.request(list).status(), v1::STATUS_CODE_OK);
  send_and_receive(kLast + 1);
  send_and_receive(kLast + 2);
  send_udp(frame(kLast + 3, kLast + 3));
  ASSERT_TRUE(eventually([&] { return frames_applied(rig_id) >= applied + 21; }));
  EXPECT_FALSE(next_frame(viewer, std::chrono::milliseconds(300)));
  EXPECT_TRUE(eventually([&] { return subscriber("slow-viewer").frames_sent() == 5; }));
}

TEST_F(FlowControlTest, ASubscriberWithoutFlowControlBesideItGetsEveryFrame) {
  TcpClient control(io_, server_->tcp_port());
  ASSERT_TRUE(control.hello("control"));
  const std::uint32_t rig_id = set_up_rig(control);
  frame_two_applied(rig_id);  // as above
  TcpClient viewer(io_, server_->tcp_port());
  ASSERT_TRUE(viewer.hello("slow-viewer"));
  ASSERT_EQ(viewer.request(flow_controlled(rig_id, 1)).status(), v1::STATUS_CODE_OK);
  TcpClient renderer(io_, server_->tcp_port());
  ASSERT_TRUE(renderer.hello("renderer"));
  ASSERT_EQ(renderer.request(subscribe_request(rig_id)).status(), v1::STATUS_CODE_OK);

  // Frame 3 reaches the viewer (its one credit); 4 to 12 follow, paced so that the rig
  // applies every one (its mailbox drops nothing): the renderer gets them all, the viewer
  // none (4 waits, 5 to 12 each supersede the one waiting).
  send_udp(frame(3, 3));
  const std::optional<v1::VertexFrame> first = next_frame(viewer);
  ASSERT_TRUE(first);
  EXPECT_EQ(first->source_sequence(), 3u);
  for (std::uint64_t s = 4; s <= 12; ++s) {
    const std::uint64_t applied = frames_applied(rig_id);
    send_udp(frame(s, s));
    ASSERT_TRUE(eventually([&] { return frames_applied(rig_id) > applied; }));
  }
  for (std::uint64_t s = 3; s <= 12; ++s) {
    const std::optional<v1::VertexFrame> f = next_frame(renderer);
    ASSERT_TRUE(f) << "the renderer lost source frame " << s;
    EXPECT_EQ(f->source_sequence(), s);
  }
  EXPECT_FALSE(next_frame(viewer, std::chrono::milliseconds(300)));
  EXPECT_EQ(subscriber("renderer").frames_superseded(), 0u);
  EXPECT_TRUE(eventually([&] { return subscriber("slow-viewer").frames_superseded() == 8; }));
}

TEST_F(FlowControlTest, StrayAcknowledgementsAndTooManyInFlightAreRefused) {
  TcpClient control(io_, server_->tcp_port());
  ASSERT_TRUE(control.hello("control"));
  const std::uint32_t rig_id = set_up_rig(control);

  const v1::Reply too_many = control.request(flow_controlled(rig_id, 65));
  EXPECT_EQ(too_many.status(), v1::STATUS_CODE_INVALID_ARGUMENT);
  EXPECT_NE(too_many.message().find("more than 64"), std::string::npos) << too_many.message();

  // An ack of a rig subscribed without flow control, and of one never subscribed.
  ASSERT_EQ(control.request(subscribe_request(rig_id)).status(), v1::STATUS_CODE_OK);
  for (const std::uint32_t id : {rig_id, rig_id + 100}) {
    v1::Envelope ack;
    ack.mutable_frame_ack()->set_rig_id(id);
    ack.mutable_frame_ack()->set_frame_count(1);
    control.send(ack);
  }
  EXPECT_TRUE(eventually([&] { return server_->bad_input_count(BadInput::kStrayFrameAck) == 2; }));
  // The connection goes on.
  v1::Request list;
  list.mutable_list_rigs();
  EXPECT_EQ(control.request(list).status(), v1::STATUS_CODE_OK);
}

}  // namespace
