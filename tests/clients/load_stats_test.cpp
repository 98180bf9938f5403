// facerelay-load's pure parts (clients/load/): percentiles, ratios and medians, the
// /proc/PID/stat parser, the Prometheus sum, the envelope size and the command line;
// and the loopback floor's own protocol on 127.0.0.1 (frames arrive, decode and count,
// in both encodings). No assertion depends on timing.

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "clients/common/command_line.h"
#include "clients/load/daemon_metrics.h"
#include "clients/load/latency_summary.h"
#include "clients/load/load_options.h"
#include "clients/load/loopback_floor.h"
#include "clients/load/proc_stat.h"
#include "clients/load/run_tally.h"
#include "proto/wire/framing.h"
#include "proto/wire/vertex_encoding.h"

namespace facerelay::load {
namespace {

std::vector<double> one_to(int n) {
  std::vector<double> v;
  for (int i = n; i >= 1; --i) v.push_back(i);  // descending: summarize must sort
  return v;
}

TEST(LatencySummary, NearestRankPercentiles) {
  const LatencySummary s = summarize(one_to(1000));
  EXPECT_EQ(s.count, 1000u);
  EXPECT_EQ(s.p50, 500.0);
  EXPECT_EQ(s.p99, 990.0);
  EXPECT_EQ(s.p999, 999.0);
  EXPECT_EQ(s.max, 1000.0);
  // With fewer than 1000 values p99.9 is the maximum.
  const LatencySummary small = summarize(one_to(10));
  EXPECT_EQ(small.p50, 5.0);
  EXPECT_EQ(small.p99, 10.0);
  EXPECT_EQ(small.p999, 10.0);
}

TEST(LatencySummary, EmptyAndSingle) {
  const LatencySummary empty = summarize({});
  EXPECT_EQ(empty.count, 0u);
  EXPECT_EQ(empty.p50, 0.0);
  EXPECT_EQ(empty.max, 0.0);
  const LatencySummary one = summarize({42.0});
  EXPECT_EQ(one.p50, 42.0);
  EXPECT_EQ(one.p999, 42.0);
  EXPECT_EQ(quantile(std::vector<double>{1.0, 2.0}, 0.0), 1.0);
}

TEST(LatencySummary, Median) {
  EXPECT_EQ(median({}), 0.0);
  EXPECT_EQ(median({3.0}), 3.0);
  EXPECT_EQ(median({5.0, 1.0, 3.0}), 3.0);
  EXPECT_EQ(median({4.0, 1.0, 3.0, 2.0}), 2.5);
}

TEST(LatencySummary, RatiosPerPercentile) {
  LatencySummary e2e{100, 300.0, 900.0, 1200.0, 1500.0};
  LatencySummary floor{100, 200.0, 300.0, 600.0, 700.0};
  const LatencyRatios r = latency_ratios(e2e, floor);
  EXPECT_DOUBLE_EQ(r.p50, 1.5);
  EXPECT_DOUBLE_EQ(r.p99, 3.0);
  EXPECT_DOUBLE_EQ(r.p999, 2.0);
  // A floor without frames gives 0, not infinity.
  const LatencyRatios none = latency_ratios(e2e, LatencySummary{});
  EXPECT_EQ(none.p50, 0.0);
  EXPECT_EQ(none.p999, 0.0);
}

TEST(LatencySummary, WorstRigIsTheLargestRatioPerPercentile) {
  const std::vector<LatencySummary> e2e{{10, 300.0, 600.0, 900.0, 1000.0},
                                        {10, 200.0, 900.0, 900.0, 1000.0},
                                        {0, 0.0, 0.0, 0.0, 0.0}};
  const std::vector<LatencySummary> floor{
      {10, 100.0, 400.0, 600.0, 700.0}, {10, 200.0, 300.0, 300.0, 400.0}, {10, 1.0, 1.0, 1.0, 1.0}};
  const LatencyRatios w = worst_ratios(e2e, floor);
  EXPECT_DOUBLE_EQ(w.p50, 3.0);   // rig 0
  EXPECT_DOUBLE_EQ(w.p99, 3.0);   // rig 1
  EXPECT_DOUBLE_EQ(w.p999, 3.0);  // rig 1; rig 2 has no daemon frames and is skipped
}

TEST(LatencySummary, MedianOfRunsPerPercentile) {
  const std::vector<LatencyRatios> runs{{1.0, 5.0, 2.0}, {3.0, 1.0, 2.0}, {2.0, 2.0, 9.0}};
  const LatencyRatios m = median_ratios(runs);
  EXPECT_EQ(m.p50, 2.0);
  EXPECT_EQ(m.p99, 2.0);
  EXPECT_EQ(m.p999, 2.0);
  EXPECT_EQ(median_ratios({}).p50, 0.0);
}

TEST(LatencySummary, MegabytesPerSecond) {
  EXPECT_DOUBLE_EQ(megabytes_per_second(5'000'000, 2.0), 2.5);
  EXPECT_EQ(megabytes_per_second(5'000'000, 0.0), 0.0);
}

TEST(ProcStat, UserAndSystemTicks) {
  const std::string text =
      "4242 (facerelayd) S 1 4242 4242 0 -1 4194560 1203 0 0 0 731 129 0 0 20 0 5 0 "
      "123456 1000000 2000 18446744073709551615 1 1 0 0 0 0 0 0 0 0 0 0 17 1 0 0 0 0 0\n";
  const std::optional<ProcessCpu> cpu = parse_proc_stat(text);
  ASSERT_TRUE(cpu.has_value());
  EXPECT_EQ(cpu->user_ticks, 731u);
  EXPECT_EQ(cpu->system_ticks, 129u);
  EXPECT_EQ(cpu->total(), 860u);
}

TEST(ProcStat, CommandWithSpacesAndParentheses) {
  const std::optional<ProcessCpu> cpu =
      parse_proc_stat("7 (a (b) c) R 1 7 7 0 -1 0 0 0 0 0 15 3 0 0 20 0 1 0 9 9 9");
  ASSERT_TRUE(cpu.has_value());
  EXPECT_EQ(cpu->user_ticks, 15u);
  EXPECT_EQ(cpu->system_ticks, 3u);
}

TEST(ProcStat, BrokenTextIsNoReading) {
  EXPECT_FALSE(parse_proc_stat("").has_value());
  EXPECT_FALSE(parse_proc_stat("12 facerelayd S 1 2 3").has_value());            // no ')'
  EXPECT_FALSE(parse_proc_stat("12 (facerelayd) S 1 2 3 4 5 6 7").has_value());  // too short
  EXPECT_FALSE(parse_proc_stat("1 (x) S 1 1 1 0 -1 0 0 0 0 0 1x 3 0").has_value());
}

TEST(ProcStat, ReadsThisProcess) {
  EXPECT_TRUE(read_process_cpu(0).has_value());
  EXPECT_GT(clock_ticks_per_second(), 0);
}

TEST(ProcStat, LoadAverage) {
  EXPECT_EQ(parse_load_average("0.52 0.58 0.59 1/467 12345\n"), 0.52);
  EXPECT_EQ(parse_load_average("12.00 1 1 1/1 1"), 12.0);
  EXPECT_FALSE(parse_load_average("").has_value());
  EXPECT_FALSE(parse_load_average("x 1 1").has_value());
  EXPECT_TRUE(read_load_average().has_value());
}

TEST(ProcStat, CpuPercentOfOneCore) {
  const ProcessCpu before{100, 50}, after{250, 100};
  EXPECT_DOUBLE_EQ(cpu_percent(before, after, 2.0, 100), 100.0);  // 2 s of CPU in 2 s
  EXPECT_DOUBLE_EQ(cpu_percent(before, after, 0.5, 100), 400.0);
  EXPECT_EQ(cpu_percent(before, after, 0.0, 100), 0.0);
  EXPECT_EQ(cpu_percent(after, before, 1.0, 100), 0.0);  // went back: a new process
}

TEST(DaemonMetrics, SumsTheSamplesOfOneMetric) {
  const std::string text =
      "# HELP facerelay_drops_total Inputs dropped by reason.\n"
      "# TYPE facerelay_drops_total counter\n"
      "facerelay_drops_total{reason=\"malformed\"} 2\n"
      "facerelay_drops_total{reason=\"subscriber_queue\"} 17\n"
      "facerelay_drops_total_extra{reason=\"subscriber_queue\"} 1000\n"
      "facerelay_drops_totally 5\n"
      "facerelay_uptime_seconds 12.5\n";
  EXPECT_EQ(metric_sum(text, "facerelay_drops_total", "reason=\"subscriber_queue\""), 17.0);
  EXPECT_EQ(metric_sum(text, "facerelay_drops_total"), 19.0);
  EXPECT_EQ(metric_sum(text, "facerelay_uptime_seconds"), 12.5);
  EXPECT_FALSE(metric_sum(text, "facerelay_missing").has_value());
  EXPECT_FALSE(metric_sum("facerelay_x{a=\"b\"} many\n", "facerelay_x").has_value());
}

TEST(RunTally, EnvelopeSizeIsTheDelimitedEnvelope) {
  for (const std::size_t payload : {0u, 100u, 20'000u, 320'628u}) {
    v1::Envelope envelope;
    v1::VertexFrame& f = *envelope.mutable_vertex_frame();
    f.set_rig_id(3);
    f.set_sequence(123456789);
    f.set_capture_time_ns(1'700'000'000'000'000'000ull);
    f.set_vertex_count(static_cast<std::uint32_t>(payload / 12));
    f.set_encoding(v1::VERTEX_ENCODING_FLOAT32);
    f.mutable_payload()->assign(payload, 'x');
    EXPECT_EQ(envelope_size(f), wire::delimited_size(envelope)) << payload;
  }
}

TEST(RigTally, MergeAddsFramesAndCounters) {
  RigTally a, b;
  a.latencies_us = {1.0, 2.0};
  a.frames = 2;
  a.bytes = 200;
  a.frame_bytes = 100;
  a.sequence.missing = 3;
  b.latencies_us = {3.0};
  b.frames = 1;
  b.bytes = 150;
  b.frame_bytes = 150;
  b.sequence.missing = 1;
  b.source_sequence.gaps = 2;
  a.merge(b);
  EXPECT_EQ(a.latencies_us.size(), 3u);
  EXPECT_EQ(a.frames, 3u);
  EXPECT_EQ(a.bytes, 350u);
  EXPECT_EQ(a.frame_bytes, 150u);
  EXPECT_EQ(a.sequence.missing, 4u);
  EXPECT_EQ(a.source_sequence.gaps, 2u);
}

TEST(LoadOptions, Defaults) {
  const LoadOptions o = parse_load_options({"--rig", "target_a"});
  EXPECT_EQ(o.control.host, "127.0.0.1");
  EXPECT_EQ(o.control.port, 7401);
  EXPECT_EQ(o.udp.port, 7400);
  EXPECT_EQ(o.rigs, std::vector<std::string>{"target_a"});
  EXPECT_EQ(o.sources, 1u);
  EXPECT_EQ(o.subscribers, 1u);
  EXPECT_EQ(o.rate_hz, 120.0);
  EXPECT_FALSE(o.is_as_fast_as_possible);
  EXPECT_EQ(o.encoding, v1::VERTEX_ENCODING_FLOAT32);
  EXPECT_EQ(o.duration_s, 10.0);
  EXPECT_EQ(o.repeat, 1u);
  EXPECT_FALSE(o.daemon_pid.has_value());
  EXPECT_FALSE(o.metrics.has_value());
  EXPECT_EQ(o.synth.rate_hz, 120.0);  // the take is made at the rate it is sent
}

TEST(LoadOptions, EveryOption) {
  const LoadOptions o = parse_load_options({"--control",
                                            "127.0.0.1:9001",
                                            "--udp=127.0.0.1:9000",
                                            "--register",
                                            "a=rigs/a.rig",
                                            "--register",
                                            "b=/tmp/x=y.rig",
                                            "--rig",
                                            "7",
                                            "--sources",
                                            "2",
                                            "--source-id",
                                            "40",
                                            "--subscribers",
                                            "3",
                                            "--rate",
                                            "60",
                                            "--encoding",
                                            "int16",
                                            "--duration",
                                            "2.5",
                                            "--warmup",
                                            "0",
                                            "--repeat",
                                            "4",
                                            "--daemon-pid",
                                            "1234",
                                            "--metrics",
                                            "127.0.0.1:9002",
                                            "--json",
                                            "out/load.json",
                                            "--head-motion",
                                            "synthetic",
                                            "--noise-mm",
                                            "0.5",
                                            "--dropout-rate",
                                            "0.02",
                                            "--seed",
                                            "9",
                                            "--apply-rig",
                                            "c.rig",
                                            "--quiet"});
  EXPECT_EQ(o.control.port, 9001);
  EXPECT_EQ(o.udp.port, 9000);
  ASSERT_EQ(o.registers.size(), 2u);
  EXPECT_EQ(o.registers[0].name, "a");
  EXPECT_EQ(o.registers[0].path, "rigs/a.rig");
  EXPECT_EQ(o.registers[1].name, "b");
  EXPECT_EQ(o.registers[1].path, "/tmp/x=y.rig");
  EXPECT_EQ(o.rigs, std::vector<std::string>{"7"});
  EXPECT_EQ(o.sources, 2u);
  EXPECT_EQ(o.first_source_id, 40u);
  EXPECT_EQ(o.subscribers, 3u);
  EXPECT_EQ(o.rate_hz, 60.0);
  EXPECT_EQ(o.synth.rate_hz, 60.0);
  EXPECT_EQ(o.encoding, v1::VERTEX_ENCODING_DELTA_INT16);
  EXPECT_EQ(o.duration_s, 2.5);
  EXPECT_EQ(o.warmup_s, 0.0);
  EXPECT_EQ(o.repeat, 4u);
  EXPECT_EQ(o.daemon_pid, 1234);
  ASSERT_TRUE(o.metrics.has_value());
  EXPECT_EQ(o.metrics->port, 9002);
  EXPECT_EQ(o.json_path, "out/load.json");
  EXPECT_EQ(o.synth.head_motion, HeadMotion::Synthetic);
  EXPECT_EQ(o.synth.noise_mm, 0.5);
  EXPECT_EQ(o.synth.dropout_rate, 0.02);
  EXPECT_EQ(o.synth.seed, 9u);
  EXPECT_EQ(o.apply_rigs, std::vector<std::string>{"c.rig"});
  EXPECT_TRUE(o.is_quiet);
}

TEST(LoadOptions, AsFastAsPossibleAndRigCount) {
  const LoadOptions o =
      parse_load_options({"--rigs", "32", "--as-fast-as-possible", "--window", "8"});
  EXPECT_EQ(o.rig_count, 32u);
  EXPECT_TRUE(o.is_as_fast_as_possible);
  EXPECT_EQ(o.window, 8u);
}

TEST(LoadOptions, RefusesWhatCannotRun) {
  using Args = std::vector<std::string>;
  const std::vector<Args> bad{
      {},                                        // no rigs
      {"--rigs", "2", "--rig", "a"},             // --rigs with --rig
      {"--rigs", "2", "--register", "a=a.rig"},  // --rigs with --register
      {"--rigs", "0"},                           // zero rigs
      {"--register", "a"},                       // not NAME=PATH
      {"--register", "=a.rig"},                  // no name
      {"--rig", "a", "--rate", "60", "--as-fast-as-possible"},
      {"--rig", "a", "--window", "3"},  // --window without AFAP
      {"--rig", "a", "--rate", "0"},
      {"--rig", "a", "--rate", "fast"},
      {"--rig", "a", "--encoding", "float16"},
      {"--rig", "a", "--subscribers", "0"},
      {"--rig", "a", "--repeat", "0"},
      {"--rig", "a", "--sources", "2"},  // more sources than rigs
      {"--rig", "a", "--duration", "0"},
      {"--rig", "a", "--control", "localhost"},  // no port
      {"--rig", "a", "--udp", "127.0.0.1:70000"},
      {"--rig", "a", "--head-motion", "wild"},
      {"--rig", "a", "--upload"},  // --upload without --register
      {"--rig", "a", "--source-id", "0"},
      {"--rig", "a", "--daemon-pid", "0"},
      {"--rig", "a", "--frobnicate"},
      {"--rig", "a", "stray"},
  };
  for (const Args& args : bad) {
    std::string joined;
    for (const std::string& a : args) joined += a + " ";
    EXPECT_THROW(parse_load_options(args), cli::UsageError) << joined;
  }
}

// The floor's protocol on loopback: receivers are client::Client subscribers, the floor
// answers their Hello and subscribe as the daemon does (with the rest poses for
// delta-int16), and every frame decodes. Two connections, a small rig, a short run.
FloorFrame small_frame(std::uint32_t rig_id, v1::VertexEncoding encoding) {
  constexpr std::size_t kVertices = 500;
  FloorFrame f;
  f.frame.set_rig_id(rig_id);
  f.frame.set_vertex_count(kVertices);
  f.frame.set_encoding(encoding);
  std::vector<float> positions(3 * kVertices);
  for (std::size_t i = 0; i < positions.size(); ++i) positions[i] = 0.01f * static_cast<float>(i);
  if (encoding == v1::VERTEX_ENCODING_FLOAT32) {
    f.frame.mutable_payload()->resize(wire::float32_payload_size(kVertices));
    wire::encode_float32(
        positions, std::as_writable_bytes(
                       std::span(f.frame.mutable_payload()->data(), f.frame.payload().size())));
  } else {
    f.rest.assign(3 * kVertices, 1.0f);
    f.frame.mutable_payload()->resize(wire::delta_int16_payload_size(kVertices));
    const wire::DeltaInt16Encoding e =
        wire::encode_delta_int16(positions, f.rest,
                                 std::as_writable_bytes(std::span(f.frame.mutable_payload()->data(),
                                                                  f.frame.payload().size())));
    f.frame.set_scale(e.scale);
  }
  return f;
}

void expect_floor_delivers(v1::VertexEncoding encoding) {
  const std::vector<FloorFrame> frames{small_frame(1, encoding), small_frame(2, encoding)};
  std::atomic<bool> interrupted{false};
  FloorOptions options;
  options.connections = 2;
  options.encoding = encoding;
  options.rate_hz = 200.0;
  options.warmup_s = 0.05;
  options.duration_s = 0.3;
  options.interrupted = &interrupted;
  const RunTally run = loopback_floor(frames, options);
  ASSERT_EQ(run.rigs.size(), 2u);
  EXPECT_GT(run.ticks, 0u);
  for (const RigTally& r : run.rigs) {
    EXPECT_GT(r.frames, 0u);
    EXPECT_EQ(r.frames, r.latencies_us.size());
    EXPECT_EQ(r.sequence.missing, 0u);
    // Sequences and times are set per tick: a few bytes beyond the template's.
    EXPECT_GE(r.frame_bytes, envelope_size(frames[0].frame));
    EXPECT_LE(r.frame_bytes, envelope_size(frames[0].frame) + 40);
  }
  EXPECT_EQ(run.sender_drops, 0u);
}

TEST(LoopbackFloor, DeliversFloat32ToEveryConnection) {
  expect_floor_delivers(v1::VERTEX_ENCODING_FLOAT32);
}

TEST(LoopbackFloor, DeliversDeltaInt16WithTheRestPoses) {
  expect_floor_delivers(v1::VERTEX_ENCODING_DELTA_INT16);
}

}  // namespace
}  // namespace facerelay::load
