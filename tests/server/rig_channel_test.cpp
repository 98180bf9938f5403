// RigChannel's own path, without sockets: the bounded mailbox (a rig behind its source
// drops its oldest waiting frames, keeps the newest, applies calibrations in order), the
// frame buffers reused once their subscribers let go, and RigMailbox and FrameBufferPool
// on their own.

#include <gtest/gtest.h>

#include <condition_variable>
#include <cstring>
#include <future>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>

#include "proto/facerelay.pb.h"
#include "proto/wire/framing.h"
#include "server/bad_input.h"
#include "server/frame_buffer_pool.h"
#include "server/rig_channel.h"
#include "server/rig_mailbox.h"

namespace facerelay::server {
namespace {

std::shared_ptr<const MarkerSample> sample(const std::shared_ptr<const Description>& description,
                                           std::uint64_t sequence, float x = 0.0f) {
  auto s = std::make_shared<MarkerSample>();
  s->description = description;
  s->sequence = sequence;
  s->positions = {x, 0.0f, 0.0f};
  s->validity = {1};
  return s;
}

std::shared_ptr<const Description> one_marker_description() {
  auto d = std::make_shared<Description>();
  d->source_id = 3;
  d->revision = 1;
  d->marker_names = {"m"};
  d->units = Units::Centimetres;
  return d;
}

// Two vertices that follow the marker's x; apply blocks while the gate is closed, and says
// when it has started.
class GateStage final : public RemapStage {
 public:
  std::size_t vertex_count() const override { return 2; }
  std::span<const float> rest_positions() const override { return rest_; }
  Units units() const override { return Units::Centimetres; }
  std::span<const std::string> marker_names() const override { return names_; }
  void calibrate(std::span<const float> markers, std::span<const std::uint8_t>) override {
    neutral_x_ = markers[0];
  }
  FrameOutput apply(std::span<const float> markers, std::span<const std::uint8_t>,
                    std::span<float> out) override {
    std::unique_lock lock(mutex_);
    ++started_;
    changed_.notify_all();
    changed_.wait(lock, [&] { return open_; });
    for (std::size_t i = 0; i < out.size(); ++i) out[i] = rest_[i] + markers[0] - neutral_x_;
    return {};
  }

  void open() {
    std::lock_guard lock(mutex_);
    open_ = true;
    changed_.notify_all();
  }
  void wait_started(int n) {
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [&] { return started_ >= n; });
  }

 private:
  std::vector<float> rest_{0, 0, 0, 1, 1, 1};
  std::vector<std::string> names_{"m"};
  float neutral_x_ = 0.0f;
  std::mutex mutex_;
  std::condition_variable changed_;
  bool open_ = false;
  int started_ = 0;
};

// Parses every frame it gets and keeps what the test looks at.
class RecordingSubscriber final : public Subscriber {
 public:
  void deliver(std::uint32_t, std::shared_ptr<const std::string> frame) override {
    wire::DelimitedDecoder decoder;
    decoder.append(*frame);
    const wire::DecodeResult decoded = decoder.next();
    ASSERT_EQ(decoded.status, wire::DecodeStatus::kMessage);
    v1::Envelope envelope;
    ASSERT_TRUE(
        envelope.ParseFromArray(decoded.message.data(), static_cast<int>(decoded.message.size())));
    std::lock_guard lock(mutex_);
    source_sequences_.push_back(envelope.vertex_frame().source_sequence());
    float first_x = 0.0f;
    std::memcpy(&first_x, envelope.vertex_frame().payload().data(), sizeof first_x);
    first_x_.push_back(first_x);
  }
  std::vector<std::uint64_t> source_sequences() const {
    std::lock_guard lock(mutex_);
    return source_sequences_;
  }
  std::vector<float> first_x() const {
    std::lock_guard lock(mutex_);
    return first_x_;
  }

 private:
  mutable std::mutex mutex_;
  std::vector<std::uint64_t> source_sequences_;
  std::vector<float> first_x_;
};

TEST(RigMailbox, DropsTheOldestFrameBeyondItsBoundButNeverAControl) {
  RigMailbox mailbox(3);
  const auto description = one_marker_description();
  EXPECT_TRUE(mailbox.post_frame(sample(description, 1)).schedule_drain);
  EXPECT_FALSE(mailbox.post_control([] {}).schedule_drain);
  EXPECT_FALSE(mailbox.post_frame(sample(description, 2)).schedule_drain);
  EXPECT_FALSE(mailbox.post_frame(sample(description, 3)).dropped);
  const RigMailbox::Posted fourth = mailbox.post_frame(sample(description, 4));
  ASSERT_TRUE(fourth.dropped);
  EXPECT_EQ(fourth.dropped->sequence, 1u);
  EXPECT_FALSE(fourth.schedule_drain);

  // The control keeps its place: it was posted after frame 1, before frame 2.
  std::vector<std::string> order;
  while (std::optional<RigMailbox::Item> item = mailbox.take()) {
    order.push_back(item->frame ? std::to_string(item->frame->sequence) : "control");
  }
  EXPECT_EQ(order, (std::vector<std::string>{"control", "2", "3", "4"}));
  // Empty: idle again, the next post asks for a drain.
  EXPECT_TRUE(mailbox.post_frame(sample(description, 5)).schedule_drain);
  EXPECT_THROW(RigMailbox(0), std::invalid_argument);
}

TEST(FrameBufferPool, ReusesABufferOnlyOnceEveryHolderLetGo) {
  FrameBufferPool pool(2);
  std::shared_ptr<std::string> a = pool.acquire();
  a->assign(100, 'a');
  const std::string* a_address = a.get();
  std::shared_ptr<const std::string> held_by_subscriber = a;
  a.reset();
  std::shared_ptr<std::string> b = pool.acquire();
  EXPECT_NE(b.get(), a_address) << "a buffer still held by a subscriber was handed out again";
  b.reset();
  held_by_subscriber.reset();
  std::shared_ptr<std::string> c = pool.acquire();
  std::shared_ptr<std::string> d = pool.acquire();
  EXPECT_TRUE(c.get() == a_address || d.get() == a_address);
  EXPECT_NE(c.get(), d.get());
  // Both kept buffers are in use: a third is allocated, and not kept.
  std::shared_ptr<std::string> e = pool.acquire();
  EXPECT_NE(e.get(), c.get());
  EXPECT_NE(e.get(), d.get());
  EXPECT_EQ(pool.allocated(), 3u);
  EXPECT_EQ(pool.reused(), 2u);
}

TEST(FrameBufferPool, ABufferReleasedAfterThePoolIsGoneIsFreed) {
  std::shared_ptr<const std::string> held;
  {
    FrameBufferPool pool;
    std::shared_ptr<std::string> buffer = pool.acquire();
    buffer->assign(1000, 'x');
    held = std::move(buffer);
  }
  EXPECT_EQ(held->size(), 1000u);
  held.reset();  // the deleter finds no pool: the buffer is deleted (ASan: no leak, no use after
                 // free)
}

class RigChannelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto stage = std::make_unique<GateStage>();
    stage_ = stage.get();
    channel_ = std::make_shared<RigChannel>(io_, 1, "gate", "gate.rig", "test", std::move(stage),
                                            RigChannelContext{bad_input_, latencies_});
    channel_->bind(description_->source_id);
    ASSERT_EQ(channel_->calibrate(*sample(description_, 0, 10.0f)), "");
    channel_->subscribe(subscriber_, Subscription{});
    runner_ = std::thread([this] { io_.run(); });
  }
  void TearDown() override {
    stage_->open();
    work_.reset();
    runner_.join();
  }

  boost::asio::io_context io_;
  boost::asio::executor_work_guard<boost::asio::io_context::executor_type> work_{
      io_.get_executor()};
  std::thread runner_;
  BadInputCounters bad_input_;
  StageLatencies latencies_;
  std::shared_ptr<const Description> description_ = one_marker_description();
  GateStage* stage_ = nullptr;
  std::shared_ptr<RigChannel> channel_;
  std::shared_ptr<RecordingSubscriber> subscriber_ = std::make_shared<RecordingSubscriber>();
};

TEST_F(RigChannelTest, ARigBehindItsSourceDropsItsOldestWaitingFramesAndKeepsTheNewest) {
  channel_->post_frame(sample(description_, 1, 11.0f));
  stage_->wait_started(1);  // frame 1 is being applied, the strand is busy
  constexpr std::uint64_t kLast = 30;
  for (std::uint64_t k = 2; k <= kLast; ++k)
    channel_->post_frame(sample(description_, k, 10.0f + k));
  stage_->open();
  const std::size_t waiting = RigMailbox::kDefaultMaxFrames;
  const std::uint64_t dropped = kLast - 1 - waiting;
  for (int i = 0; i < 500 && channel_->frames_applied() < 1 + waiting; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(channel_->frames_applied(), 1 + waiting);
  EXPECT_EQ(channel_->frames_skipped(), dropped);
  EXPECT_EQ(channel_->stats().frames_skipped(), dropped);
  EXPECT_EQ(bad_input_.count(BadInput::kRigOverloaded), dropped);
  std::vector<std::uint64_t> expected{1};
  for (std::uint64_t k = kLast - waiting + 1; k <= kLast; ++k) expected.push_back(k);
  EXPECT_EQ(subscriber_->source_sequences(), expected);
  // The vertices are of their own frame: x follows the marker minus the neutral's 10.
  const std::vector<float> x = subscriber_->first_x();
  ASSERT_EQ(x.size(), expected.size());
  for (std::size_t i = 0; i < x.size(); ++i) EXPECT_FLOAT_EQ(x[i], float(expected[i])) << i;
}

TEST_F(RigChannelTest, ACalibrationWaitsForTheFramesBeforeItAndIsNeverDropped) {
  channel_->post_frame(sample(description_, 1, 11.0f));
  stage_->wait_started(1);
  channel_->post_frame(sample(description_, 2, 12.0f));
  std::promise<std::string> calibrated;
  channel_->post_calibrate(sample(description_, 0, 2.0f),
                           [&](std::string error) { calibrated.set_value(std::move(error)); });
  // Enough frames after it to drop every frame that waits, but not the calibration.
  for (std::uint64_t k = 3; k <= 2 + RigMailbox::kDefaultMaxFrames; ++k) {
    channel_->post_frame(sample(description_, k, 10.0f + k));
  }
  stage_->open();
  std::future<std::string> done = calibrated.get_future();
  ASSERT_EQ(done.wait_for(std::chrono::seconds(5)), std::future_status::ready);
  EXPECT_EQ(done.get(), "");
  for (int i = 0; i < 500 && channel_->frames_applied() < 1 + RigMailbox::kDefaultMaxFrames; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  // Frame 2 was dropped (the oldest waiting frame), the calibration ran before frames 3…10,
  // whose vertices are against the new neutral 2.
  const std::vector<std::uint64_t> sequences = subscriber_->source_sequences();
  const std::vector<float> x = subscriber_->first_x();
  ASSERT_EQ(sequences.size(), 1 + RigMailbox::kDefaultMaxFrames);
  EXPECT_EQ(sequences.front(), 1u);
  EXPECT_FLOAT_EQ(x.front(), 1.0f);  // against the first neutral, 10
  for (std::size_t i = 1; i < sequences.size(); ++i) {
    EXPECT_EQ(sequences[i], i + 2);
    EXPECT_FLOAT_EQ(x[i], 10.0f + float(sequences[i]) - 2.0f) << "frame " << sequences[i];
  }
  EXPECT_EQ(channel_->frames_skipped(), 1u);
}

}  // namespace
}  // namespace facerelay::server
