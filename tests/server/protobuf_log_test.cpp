// protobuf's own log lines (server/protobuf_log.h): a peer sending envelopes whose string
// fields are not UTF-8 gets each of them refused and counted, and protobuf's line about
// each reaches the daemon's log at its rate limit, not once per message on stderr.

#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <spdlog/sinks/base_sink.h>
#include <spdlog/spdlog.h>

#include "server/protobuf_log.h"
#include "tests/server/daemon_fixture.h"

namespace {

namespace v1 = facerelay::v1;
using facerelay::server::BadInput;
using facerelay::server::protobuf_log_counts;
using facerelay::server::route_protobuf_log;
using namespace facerelay::test::fixture;

/// Keeps the lines spdlog formats, for the test to read.
class LineSink : public spdlog::sinks::base_sink<std::mutex> {
 public:
  std::size_t count_containing(const std::string& text) {
    std::lock_guard lock(mutex_);
    std::size_t n = 0;
    for (const std::string& line : lines_) n += line.find(text) != std::string::npos ? 1 : 0;
    return n;
  }

 protected:
  void sink_it_(const spdlog::details::log_msg& message) override {
    lines_.emplace_back(message.payload.begin(), message.payload.end());
  }
  void flush_() override {}

 private:
  std::vector<std::string> lines_;  // under base_sink's mutex_
};

class ProtobufLogTest : public facerelay::test::DaemonFixture {
 protected:
  void SetUp() override {
    route_protobuf_log();  // as facerelayd's main does
    DaemonFixture::SetUp();
    previous_ = spdlog::default_logger();
    sink_ = std::make_shared<LineSink>();
    spdlog::set_default_logger(std::make_shared<spdlog::logger>("protobuf_log_test", sink_));
    spdlog::set_level(spdlog::level::warn);
  }
  void TearDown() override {
    DaemonFixture::TearDown();
    spdlog::set_default_logger(previous_);
  }
  std::string scratch_name() const override { return "facerelay_protobuf_log_test"; }

  std::shared_ptr<spdlog::logger> previous_;
  std::shared_ptr<LineSink> sink_;
};

// A Hello envelope whose client_name is the two bytes ff fe: no UTF-8. Written by hand
// (a valid name, its bytes replaced), since protobuf would log serializing it.
std::string hello_with_invalid_utf8() {
  std::string bytes = hello_envelope("@@").SerializeAsString();
  const std::size_t at = bytes.find("@@");
  bytes[at] = '\xff';
  bytes[at + 1] = '\xfe';
  return bytes;
}

std::string delimited(const std::string& message) {
  std::array<std::byte, 5> prefix{};
  const std::size_t n =
      facerelay::wire::write_varint32(static_cast<std::uint32_t>(message.size()), prefix);
  return std::string(reinterpret_cast<const char*>(prefix.data()), n) + message;
}

TEST_F(ProtobufLogTest, InvalidUtf8IsCountedAndItsLogLineRateLimited) {
  constexpr std::size_t kMessages = 300;
  const auto started = std::chrono::steady_clock::now();
  const facerelay::server::ProtobufLogCounts before = protobuf_log_counts();
  v1::Envelope check;
  ASSERT_FALSE(check.ParseFromString(hello_with_invalid_utf8()))
      << "this protobuf accepts a string field that is not UTF-8: nothing to test";

  std::string flood;
  for (std::size_t i = 0; i < kMessages; ++i) flood += delimited(hello_with_invalid_utf8());
  asio::io_context io;
  TcpClient client(io, server_->tcp_port());
  client.send_bytes(flood);
  // The stream goes on after each refusal; the Welcome to a good Hello, sent after the
  // flood, says the daemon has read every message before it.
  ASSERT_TRUE(client.hello("good-after-bad"));
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();

  EXPECT_EQ(server_->bad_input_count(BadInput::kMalformedEnvelope), kMessages);
  const facerelay::server::ProtobufLogCounts after = protobuf_log_counts();
  EXPECT_GE(after.lines - before.lines, kMessages + 1)
      << "protobuf logs each string field that is not UTF-8, and the handler saw them";
  const std::size_t logged = sink_->count_containing("invalid UTF-8");
  EXPECT_GE(logged, 1u) << "protobuf's line did not reach the daemon's log";
  // A burst of 5, then one a second.
  EXPECT_LE(logged, 5u + static_cast<std::size_t>(elapsed_s) + 1u);
  EXPECT_GE(after.suppressed - before.suppressed, kMessages + 1 - logged);
}

}  // namespace
