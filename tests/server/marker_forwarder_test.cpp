// Marker forwarding (SubscribeRequest.marker_source_ids, server/marker_forwarder.h): the
// pure object with a recording subscriber, then end to end over WebSocket and TCP.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "server/marker_forwarder.h"
#include "tests/server/daemon_fixture.h"

namespace {

namespace v1 = facerelay::v1;
using facerelay::server::Description;
using facerelay::server::MarkerForwarder;
using facerelay::server::MarkerSample;
using facerelay::server::MarkerSubscriber;
using namespace facerelay::test::fixture;

class Recorder final : public MarkerSubscriber {
 public:
  struct Delivery {
    std::uint32_t source_id;
    std::shared_ptr<const std::string> description;
    std::shared_ptr<const std::string> frame;
  };
  void deliver_markers(std::uint32_t source_id, std::shared_ptr<const std::string> description,
                       std::shared_ptr<const std::string> frame) override {
    deliveries.push_back({source_id, std::move(description), std::move(frame)});
  }
  std::vector<Delivery> deliveries;
};

// The envelope of delimited bytes.
v1::Envelope parsed(const std::string& delimited) {
  facerelay::wire::DelimitedDecoder decoder;
  decoder.append(delimited);
  const facerelay::wire::DecodeResult result = decoder.next();
  v1::Envelope envelope;
  EXPECT_EQ(result.status, facerelay::wire::DecodeStatus::kMessage);
  EXPECT_TRUE(
      envelope.ParseFromArray(result.message.data(), static_cast<int>(result.message.size())));
  EXPECT_EQ(decoder.next().status, facerelay::wire::DecodeStatus::kNeedMoreData);
  return envelope;
}

std::shared_ptr<const MarkerSample> sample(std::shared_ptr<const Description> description,
                                           std::uint64_t sequence) {
  auto s = std::make_shared<MarkerSample>();
  s->description = std::move(description);
  s->sequence = sequence;
  s->capture_time_ns = 100 * sequence;
  s->positions = {1.0f, 2.0f, 3.0f, 4.0f, 5.0f, static_cast<float>(sequence)};
  s->validity = {1, 0};
  return s;
}

std::shared_ptr<const Description> description_of(std::uint32_t source, std::uint32_t revision) {
  auto d = std::make_shared<Description>();
  d->source_id = source;
  d->revision = revision;
  d->source_name = "source " + std::to_string(source);
  d->marker_names = {"m0", "m1"};
  d->units = facerelay::Units::Millimetres;
  d->frame_rate_hz = 120.0;
  return d;
}

TEST(MarkerForwarder, DescriptionFirstThenFramesEncodedOnceForEverySubscriber) {
  MarkerForwarder forwarder;
  auto a = std::make_shared<Recorder>();
  auto b = std::make_shared<Recorder>();
  auto other = std::make_shared<Recorder>();
  forwarder.subscribe(a, {3});
  forwarder.subscribe(b, {3, 3, 4});
  forwarder.subscribe(other, {4});
  EXPECT_EQ(forwarder.subscription_count(), 4u);

  const auto first = description_of(3, 1);
  forwarder.forward(sample(first, 10));
  forwarder.forward(sample(first, 11));
  ASSERT_EQ(a->deliveries.size(), 2u);
  ASSERT_EQ(b->deliveries.size(), 2u);
  EXPECT_TRUE(other->deliveries.empty());
  // One encoding of each frame and of the description, shared.
  EXPECT_EQ(a->deliveries[0].frame, b->deliveries[0].frame);
  ASSERT_TRUE(a->deliveries[0].description && b->deliveries[0].description);
  EXPECT_EQ(a->deliveries[0].description, b->deliveries[0].description);
  EXPECT_FALSE(a->deliveries[1].description) << "the description is sent once";

  const v1::Envelope described = parsed(*a->deliveries[0].description);
  ASSERT_TRUE(described.has_stream_description());
  EXPECT_EQ(described.stream_description().source_id(), 3u);
  EXPECT_EQ(described.stream_description().revision(), 1u);
  EXPECT_EQ(described.stream_description().marker_names_size(), 2);
  EXPECT_EQ(described.stream_description().unit(), v1::LENGTH_UNIT_MILLIMETER);
  EXPECT_EQ(described.stream_description().frame_rate_hz(), 120.0);
  const v1::Envelope framed = parsed(*a->deliveries[1].frame);
  ASSERT_TRUE(framed.has_marker_frame());
  EXPECT_EQ(framed.marker_frame().sequence(), 11u);
  EXPECT_EQ(framed.marker_frame().description_revision(), 1u);
  EXPECT_EQ(framed.marker_frame().capture_time_ns(), 1100u);
  EXPECT_EQ(framed.marker_frame().marker_count(), 2u);
  EXPECT_FALSE(facerelay::wire::is_marker_valid(framed.marker_frame().validity(), 1));
  EXPECT_TRUE(facerelay::wire::is_marker_valid(framed.marker_frame().validity(), 0));

  // A new description goes first again; a late subscriber gets it before its first frame.
  auto late = std::make_shared<Recorder>();
  forwarder.subscribe(late, {3});
  const auto second = description_of(3, 2);
  forwarder.forward(sample(second, 12));
  ASSERT_EQ(a->deliveries.size(), 3u);
  ASSERT_TRUE(a->deliveries[2].description);
  EXPECT_EQ(parsed(*a->deliveries[2].description).stream_description().revision(), 2u);
  ASSERT_EQ(late->deliveries.size(), 1u);
  EXPECT_EQ(late->deliveries[0].description, a->deliveries[2].description);

  // Subscribing again replaces the list; unsubscribing ends it; a gone subscriber is skipped.
  forwarder.subscribe(a, {4});
  forwarder.unsubscribe(b.get());
  late.reset();
  forwarder.forward(sample(second, 13));
  forwarder.forward(sample(description_of(4, 1), 1));
  EXPECT_EQ(a->deliveries.size(), 4u);
  EXPECT_EQ(a->deliveries[3].source_id, 4u);
  EXPECT_EQ(b->deliveries.size(), 3u) << "frames 10, 11 and 12, none after unsubscribing";
  EXPECT_EQ(other->deliveries.size(), 1u);
}

class MarkerForwardingTest : public facerelay::test::DaemonFixture {
 protected:
  std::string scratch_name() const override { return "facerelay_marker_forwarding_test"; }
};

v1::Request marker_subscription(std::uint32_t source_id) {
  v1::Request request;
  request.mutable_subscribe()->add_marker_source_ids(source_id);
  return request;
}

TEST_F(MarkerForwardingTest, DescriptionThenAcceptedFramesInOrderOverWebSocketAndTcp) {
  WsClient viewer(server_->metrics_port());
  ASSERT_TRUE(viewer.hello("viewer"));
  const v1::Reply subscribed = viewer.request(marker_subscription(kSourceId));
  ASSERT_EQ(subscribed.status(), v1::STATUS_CODE_OK) << subscribed.message();
  TcpClient tcp(io_, server_->tcp_port());
  ASSERT_TRUE(tcp.hello("tcp"));
  ASSERT_EQ(tcp.request(marker_subscription(kSourceId)).status(), v1::STATUS_CODE_OK);
  EXPECT_EQ(server_->marker_subscription_count(), 2u);

  // Each forwarded envelope is read as it comes, from both clients, so that no session
  // queue (8 frames a share) overflows on a loaded machine while the test is sending.
  const auto next = [&](int transport) {
    return transport == 0 ? viewer.receive() : tcp.receive();
  };
  const auto expect_frame = [&](const v1::MarkerFrame& sent) {
    for (int transport = 0; transport < 2; ++transport) {
      const std::optional<v1::Envelope> got = next(transport);
      ASSERT_TRUE(got && got->has_marker_frame())
          << "transport " << transport << " frame " << sent.sequence();
      EXPECT_EQ(got->marker_frame().sequence(), sent.sequence()) << "transport " << transport;
      EXPECT_EQ(got->marker_frame().description_revision(), sent.description_revision());
      EXPECT_EQ(got->marker_frame().positions(), sent.positions());
      EXPECT_EQ(got->marker_frame().validity(), sent.validity());
      EXPECT_EQ(got->marker_frame().capture_time_ns(), sent.capture_time_ns());
    }
  };

  // A description goes out with the first frame accepted under it.
  send_udp(description());
  const v1::MarkerFrame first_frame = frame(1, 1);
  send_udp(first_frame);
  for (int transport = 0; transport < 2; ++transport) {
    const std::optional<v1::Envelope> first = next(transport);
    ASSERT_TRUE(first && first->has_stream_description()) << "transport " << transport;
    EXPECT_EQ(first->stream_description().revision(), 1u);
    EXPECT_EQ(first->stream_description().source_name(), "test-source");
    EXPECT_EQ(first->stream_description().marker_names_size(),
              static_cast<int>(kSourceMarkers.size()));
    EXPECT_EQ(first->stream_description().unit(), v1::LENGTH_UNIT_CENTIMETER);
    EXPECT_EQ(first->stream_description().frame_rate_hz(), 120.0) << "transport " << transport;
  }
  expect_frame(first_frame);
  for (std::uint64_t k = 2; k <= 20; ++k) {
    const v1::MarkerFrame sent = frame(k, k);
    send_udp(sent);
    expect_frame(sent);
  }
  v1::MarkerFrame wrong = frame(21, 21);
  wrong.set_marker_count(3);  // refused by ingest: never forwarded
  send_udp(wrong);
  send_udp(description());  // the periodic repeat: not forwarded again
  send_udp(description(2));
  const v1::MarkerFrame last = frame(22, 22, 2);
  send_udp(last);
  // Next on both: the new description, then frame 22 (neither the refused frame nor the
  // repeated description came between).
  for (int transport = 0; transport < 2; ++transport) {
    const std::optional<v1::Envelope> changed = next(transport);
    ASSERT_TRUE(changed && changed->has_stream_description()) << "transport " << transport;
    EXPECT_EQ(changed->stream_description().revision(), 2u);
  }
  expect_frame(last);
  EXPECT_FALSE(viewer.receive(std::chrono::milliseconds(200))) << "nothing more was accepted";
}

// With --marker-filter one-euro the markers the rigs and the subscribers see are the
// filtered ones, timed by the frames' source_time_s: a step of +1 on every coordinate
// arrives as alpha(5 Hz, 1/120 s) of it.
class FilteredMarkerForwardingTest : public facerelay::test::DaemonFixture {
 protected:
  std::string scratch_name() const override { return "facerelay_filtered_forwarding_test"; }
  void configure(facerelay::server::ServerOptions& options) override {
    options.marker_filter = facerelay::server::MarkerFilter::one_euro;
    options.marker_filter_options.min_cutoff_hz = 5.0;
    options.marker_filter_options.beta_per_mm_s = 0.0;
  }
};

TEST_F(FilteredMarkerForwardingTest, SubscribersGetTheFilteredMarkers) {
  TcpClient tcp(io_, server_->tcp_port());
  ASSERT_TRUE(tcp.hello("tcp"));
  ASSERT_EQ(tcp.request(marker_subscription(kSourceId)).status(), v1::STATUS_CODE_OK);
  send_udp(description());
  std::vector<v1::MarkerFrame> sent;
  for (std::uint64_t k = 1; k <= 2; ++k) {
    sent.push_back(frame(k, k));
    sent.back().set_source_time_s(static_cast<double>(k) / 120.0);
    send_udp(sent.back());
    ASSERT_TRUE(eventually([&] { return frames_received() == k; }));
  }
  const std::optional<v1::Envelope> described = tcp.receive();
  ASSERT_TRUE(described && described->has_stream_description());
  const std::size_t M = kSourceMarkers.size();
  std::vector<float> first(3 * M), second(3 * M), raw(3 * M);
  std::vector<std::uint8_t> validity(M);
  for (std::vector<float>* out : {&first, &second}) {
    const std::optional<v1::Envelope> got = tcp.receive();
    ASSERT_TRUE(got && got->has_marker_frame());
    ASSERT_EQ(facerelay::wire::unpack_markers(got->marker_frame(), *out, validity),
              facerelay::wire::UnpackStatus::kOk);
  }
  ASSERT_EQ(facerelay::wire::unpack_markers(sent[0], raw, validity),
            facerelay::wire::UnpackStatus::kOk);
  EXPECT_EQ(first, raw) << "the first frame passes through";
  const double alpha = facerelay::one_euro_alpha(5.0, 1.0 / 120.0);
  for (std::size_t i = 0; i < 3 * M; ++i) EXPECT_NEAR(second[i], raw[i] + alpha, 1e-5) << i;
}

TEST_F(MarkerForwardingTest, ASubscriberThatDoesNotReadHasABoundedShareAndDropsTheOldest) {
  // Frames of 3000 markers (36 kB each) from a TCP source fill the reader's socket soon.
  constexpr std::size_t kMarkers = 3000;
  constexpr std::uint64_t kFrames = 400;
  WsClient slow(server_->metrics_port(), {}, 4096);
  ASSERT_TRUE(slow.hello("slow"));
  ASSERT_EQ(slow.request(marker_subscription(kSourceId)).status(), v1::STATUS_CODE_OK);

  TcpClient source(io_, server_->tcp_port());
  ASSERT_TRUE(source.hello("source"));
  v1::Envelope described;
  *described.mutable_stream_description() = description();
  described.mutable_stream_description()->clear_marker_names();
  for (std::size_t m = 0; m < kMarkers; ++m) {
    described.mutable_stream_description()->add_marker_names("m" + std::to_string(m));
  }
  source.send(described);
  std::vector<float> positions(3 * kMarkers, 1.0f);
  for (std::uint64_t k = 1; k <= kFrames; ++k) {
    v1::Envelope framed;
    v1::MarkerFrame& f = *framed.mutable_marker_frame();
    f.set_source_id(kSourceId);
    f.set_description_revision(1);
    f.set_sequence(k);
    positions[0] = static_cast<float>(k);
    facerelay::wire::pack_markers(positions, f);
    source.send(framed);
  }
  ASSERT_TRUE(eventually([&] { return frames_received() == kFrames; }));

  const std::optional<v1::Envelope> first = slow.receive();
  ASSERT_TRUE(first && first->has_stream_description());
  std::uint64_t received = 0;
  std::uint64_t last = 0;
  while (const std::optional<v1::Envelope> got = slow.receive(std::chrono::milliseconds(1000))) {
    ASSERT_TRUE(got->has_marker_frame());
    EXPECT_GT(got->marker_frame().sequence(), last) << "in order, the oldest dropped";
    last = got->marker_frame().sequence();
    ++received;
  }
  EXPECT_EQ(last, kFrames) << "the newest frame is never the one dropped";
  std::uint64_t dropped = 0;
  const v1::GetStatsResult stats = server_->stats();
  for (const v1::SubscriberStats& s : stats.subscribers()) {
    if (s.client_name() == "slow") dropped = s.frames_dropped();
  }
  EXPECT_GT(dropped, 0u);
  EXPECT_EQ(received + dropped, kFrames);
}

}  // namespace
