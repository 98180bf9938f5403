// Tests of facerelayd's options (config file and command line) and of its log rate
// limiter: pure code, no sockets.

#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "server/options.h"
#include "server/rate_limiter.h"
#include "test_data.h"

namespace {

using facerelay::server::CommandLine;
using facerelay::server::OptionsError;
using facerelay::server::parse_command_line;
using facerelay::server::RateLimiter;
using facerelay::server::ServerOptions;
using namespace std::chrono_literals;

std::filesystem::path write_config(const std::string& name, const std::string& text) {
  const std::filesystem::path path = facerelay::test::scratch_dir("facerelay_options_test") / name;
  std::ofstream(path) << text;
  return path;
}

// The message of the OptionsError `f` throws, or a failure when it throws none.
template <class F>
std::string options_error(F f) {
  try {
    f();
  } catch (const OptionsError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no OptionsError";
  return {};
}

TEST(ServerOptions, DefaultsAreDocumented) {
  const CommandLine parsed = parse_command_line({});
  const ServerOptions& o = parsed.options;
  EXPECT_EQ(o.bind_address, "127.0.0.1");
  EXPECT_EQ(o.udp_port, 7400);
  EXPECT_EQ(o.tcp_port, 7401);
  EXPECT_EQ(o.metrics_port, 7402);
  EXPECT_TRUE(o.state_directory.empty());
  EXPECT_GE(o.worker_threads, 1u);
  EXPECT_EQ(o.subscriber_queue_depth, 8u);
  EXPECT_EQ(o.log_level, "info");
  EXPECT_FALSE(parsed.wants_help);
  EXPECT_NE(parsed.usage.find("--subscriber-queue-depth"), std::string::npos);
}

TEST(ServerOptions, ConfigFileThenFlagsWhichWin) {
  const auto path = write_config("facerelayd_ok.conf",
                                 "# facerelayd\n"
                                 "bind_address = 0.0.0.0\n"
                                 "udp_port = 0   # ephemeral\n"
                                 "\n"
                                 "tcp_port=9001\n"
                                 "metrics_port = 9002\n"
                                 "state_directory = /var/lib/facerelay\n"
                                 "worker_threads = 3\n"
                                 "subscriber_queue_depth = 16\n"
                                 "log_level = debug\n");
  const ServerOptions o =
      parse_command_line({"--config", path.string(), "--tcp-port", "0", "--log-level=warning"})
          .options;
  EXPECT_EQ(o.bind_address, "0.0.0.0");
  EXPECT_EQ(o.udp_port, 0);
  EXPECT_EQ(o.tcp_port, 0);  // the flag wins over the file
  EXPECT_EQ(o.metrics_port, 9002);
  EXPECT_EQ(o.state_directory, std::filesystem::path("/var/lib/facerelay"));
  EXPECT_EQ(o.worker_threads, 3u);
  EXPECT_EQ(o.subscriber_queue_depth, 16u);
  EXPECT_EQ(o.log_level, "warning");
  std::filesystem::remove(path);
}

TEST(ServerOptions, UnknownKeysFlagsAndBadValuesAreClearErrors) {
  const auto unknown_key = write_config("facerelayd_unknown.conf", "udp_port = 1\nudp_prot = 2\n");
  std::string message = options_error([&] {
    parse_command_line({"--config", unknown_key.string()});
  });
  EXPECT_NE(message.find("line 2"), std::string::npos) << message;
  EXPECT_NE(message.find("udp_prot"), std::string::npos) << message;

  const auto no_equals = write_config("facerelayd_no_equals.conf", "tcp_port 7401\n");
  message = options_error([&] { parse_command_line({"--config", no_equals.string()}); });
  EXPECT_NE(message.find("key = value"), std::string::npos) << message;

  message = options_error([] { parse_command_line({"--udp-prot", "1"}); });
  EXPECT_NE(message.find("udp-prot"), std::string::npos) << message;

  for (const char* bad : {"65536", "-1", "12x", ""}) {
    message = options_error([&] { parse_command_line({"--udp-port", bad}); });
    EXPECT_NE(message.find("--udp-port"), std::string::npos) << message;
  }
  message = options_error([] { parse_command_line({"--subscriber-queue-depth", "0"}); });
  EXPECT_NE(message.find("subscriber-queue-depth"), std::string::npos) << message;
  message = options_error([] { parse_command_line({"--log-level", "loud"}); });
  EXPECT_NE(message.find("loud"), std::string::npos) << message;
  message = options_error([] { parse_command_line({"--config", "/nonexistent/facerelayd.conf"}); });
  EXPECT_NE(message.find("cannot be read"), std::string::npos) << message;
  std::filesystem::remove(unknown_key);
  std::filesystem::remove(no_equals);
}

TEST(ServerOptions, CaptureSourceIdsMayNotOverlap) {
  // Live Link Face devices take 1000..1007 by default, NatNet 2000: apart.
  const std::vector<std::string> both = {
      "--live-link-face-port", "0", "--face-kit-directory", "kit", "--natnet-server", "127.0.0.1"};
  EXPECT_NO_THROW(parse_command_line(both));
  std::vector<std::string> clash = both;
  clash.insert(clash.end(), {"--natnet-source-id", "1007"});
  try {
    parse_command_line(clash);
    ADD_FAILURE() << "a NatNet source id among the Live Link Face devices' was accepted";
  } catch (const facerelay::server::OptionsError& e) {
    EXPECT_NE(std::string(e.what()).find("1000..1007"), std::string::npos) << e.what();
  }
  clash.insert(clash.end(), {"--live-link-face-max-devices", "7"});
  EXPECT_NO_THROW(parse_command_line(clash));
}

TEST(ServerOptions, NatsIsOffByDefaultAndItsEncodingsAreAList) {
  const ServerOptions defaults = parse_command_line({}).options;
  EXPECT_TRUE(defaults.nats.empty());
  EXPECT_EQ(defaults.nats_max_pending_bytes, 16u << 20);
  EXPECT_EQ(defaults.nats_encodings,
            (std::vector<facerelay::v1::VertexEncoding>{facerelay::v1::VERTEX_ENCODING_FLOAT32,
                                                        facerelay::v1::VERTEX_ENCODING_DELTA_INT16,
                                                        facerelay::v1::VERTEX_ENCODING_DRIVE}));
  const ServerOptions set =
      parse_command_line({"--nats", "nats://127.0.0.1:4222", "--nats-encodings",
                          "drive,int16,drive", "--nats-max-pending-bytes", "1000"})
          .options;
  EXPECT_EQ(set.nats, "nats://127.0.0.1:4222");
  EXPECT_EQ(set.nats_max_pending_bytes, 1000u);
  EXPECT_EQ(set.nats_encodings,
            (std::vector<facerelay::v1::VertexEncoding>{
                facerelay::v1::VERTEX_ENCODING_DRIVE, facerelay::v1::VERTEX_ENCODING_DELTA_INT16}));
  EXPECT_THROW(parse_command_line({"--nats-encodings", "float32,"}), OptionsError);
  EXPECT_THROW(parse_command_line({"--nats-encodings", "float64"}), OptionsError);
  // Cluster mode: a node name of subject-safe characters, a bounded lease, and NATS.
  EXPECT_TRUE(defaults.nats_node.empty());
  EXPECT_EQ(defaults.nats_lease, std::chrono::milliseconds(1500));
  const ServerOptions node = parse_command_line({"--nats", "nats://127.0.0.1:4222", "--nats-node",
                                                 "node-a_1", "--nats-lease-ms", "900"})
                                 .options;
  EXPECT_EQ(node.nats_node, "node-a_1");
  EXPECT_EQ(node.nats_lease, std::chrono::milliseconds(900));
  EXPECT_THROW(parse_command_line({"--nats-node", "a"}), OptionsError);  // without --nats
  EXPECT_THROW(parse_command_line({"--nats", "nats://x", "--nats-node", "a.b"}), OptionsError);
  EXPECT_THROW(
      parse_command_line({"--nats", "nats://x", "--nats-node", "a", "--nats-lease-ms", "100"}),
      OptionsError);
  EXPECT_THROW(parse_command_line({"--nats-max-pending-bytes", "0"}), OptionsError);
}

TEST(ServerOptions, TheMarkerFilterIsOnByDefaultAndConfigurable) {
  using facerelay::server::MarkerFilter;
  const ServerOptions defaults = ServerOptions::defaults();
  EXPECT_EQ(defaults.marker_filter, MarkerFilter::one_euro);
  EXPECT_EQ(defaults.marker_filter_options.min_cutoff_hz,
            facerelay::OneEuroOptions{}.min_cutoff_hz);
  const ServerOptions o =
      parse_command_line({"--marker-filter", "none", "--marker-filter-min-cutoff-hz", "4.5",
                          "--marker-filter-beta", "0", "--marker-filter-d-cutoff-hz", "2"})
          .options;
  EXPECT_EQ(o.marker_filter, MarkerFilter::none);
  EXPECT_EQ(o.marker_filter_options.min_cutoff_hz, 4.5);
  EXPECT_EQ(o.marker_filter_options.beta_per_mm_s, 0.0);
  EXPECT_EQ(o.marker_filter_options.d_cutoff_hz, 2.0);
  EXPECT_EQ(parse_command_line({"--marker-filter", "one-euro"}).options.marker_filter,
            MarkerFilter::one_euro);
  for (const std::vector<std::string>& bad :
       {std::vector<std::string>{"--marker-filter", "kalman"},
        std::vector<std::string>{"--marker-filter-min-cutoff-hz", "0"},
        std::vector<std::string>{"--marker-filter-beta", "-1"},
        std::vector<std::string>{"--marker-filter-d-cutoff-hz", "fast"}}) {
    EXPECT_THROW(parse_command_line(bad), OptionsError) << bad[0] << " " << bad[1];
  }
}

TEST(ServerOptions, HelpIsReported) { EXPECT_TRUE(parse_command_line({"--help"}).wants_help); }

TEST(RateLimiter, BurstThenOnePerInterval) {
  RateLimiter limiter(3, 1s);
  const std::chrono::nanoseconds t0 = 100s;
  EXPECT_TRUE(limiter.allow(t0));
  EXPECT_TRUE(limiter.allow(t0));
  EXPECT_TRUE(limiter.allow(t0));
  EXPECT_FALSE(limiter.allow(t0));
  EXPECT_FALSE(limiter.allow(t0 + 500ms));
  EXPECT_EQ(limiter.take_suppressed(), 2u);
  EXPECT_EQ(limiter.take_suppressed(), 0u);
  EXPECT_TRUE(limiter.allow(t0 + 1s));
  EXPECT_FALSE(limiter.allow(t0 + 1s));
  // A long quiet spell refills the burst, no more.
  EXPECT_TRUE(limiter.allow(t0 + 60s));
  EXPECT_TRUE(limiter.allow(t0 + 60s));
  EXPECT_TRUE(limiter.allow(t0 + 60s));
  EXPECT_FALSE(limiter.allow(t0 + 60s));
}

}  // namespace
