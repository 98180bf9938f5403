// Google Benchmark: the daemon's per-frame path after ingest, on the full ICT head rig
// (target_a, ict39, ict_rig_build_options(): 26,719 vertices), without sockets. Every
// figure of issue 9's "daemon apply against in-process apply" comes from one run of this
// program, so that the ratios are of the same machine state:
//
//   StageApply               CoreRemapStage::apply alone (the Remapper behind the daemon)
//   FramePath/float32        RigChannel: post a MarkerSample to the rig's strand, gather its
//                            markers by name with the unit conversion, apply, encode one
//                            float32 frame into its final wire bytes, deliver it to one
//                            subscriber (which drops it)
//   FramePath/delta_int16    the same with one delta-int16 subscriber
//   FramePath/both           one subscriber of each encoding (two encodes per frame)
//   MemcpyFrameBytes         memcpy of a float32 frame's 12·V bytes into a fresh buffer:
//                            the cheapest a frame can be handed on
//
// Run: build/tests/frame_path_bench --benchmark_repetitions=5
//      --benchmark_report_aggregates_only=true

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <boost/asio/io_context.hpp>

#include "bench_support.h"
#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "core/rig_file.h"
#include "server/bad_input.h"
#include "server/core_remap_stage.h"
#include "server/rig_channel.h"
#include "test_data.h"

namespace {

namespace server = facerelay::server;
namespace v1 = facerelay::v1;

std::filesystem::path written_rig;  ///< the fixture's rig file, removed at exit

struct Fixture {
  std::filesystem::path rig_path;
  std::size_t vertex_count = 0;
  std::shared_ptr<const server::MarkerSample> neutral;
  std::vector<std::shared_ptr<const server::MarkerSample>> frames;
};

std::shared_ptr<const server::MarkerSample> sample_of(
    const std::shared_ptr<const server::Description>& description,
    const facerelay::bench::Markers& markers, const std::vector<std::uint8_t>& validity,
    std::uint64_t sequence) {
  auto sample = std::make_shared<server::MarkerSample>();
  sample->description = description;
  sample->sequence = sequence;
  sample->capture_time_ns = 1000 + sequence;
  for (const Eigen::Vector3d& m : markers) {
    for (int a = 0; a < 3; ++a) sample->positions.push_back(static_cast<float>(m[a]));
  }
  sample->validity = validity;
  return sample;
}

const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture f;
    const facerelay::PolygonMesh target =
        facerelay::read_obj(facerelay::test::ict_kit() / "identities/target_a.obj");
    const facerelay::MarkerLayout layout =
        facerelay::read_marker_layout(facerelay::test::ict_kit() / "markers/ict39.json");
    const facerelay::BuildResult build =
        facerelay::build_weights(target, layout, facerelay::ict_rig_build_options());
    const facerelay::Rig rig = facerelay::make_rig(target, layout, build, "target_a");
    f.vertex_count = rig.vertex_count;
    f.rig_path = std::filesystem::temp_directory_path() /
                 ("facerelay_frame_path_bench_" + std::to_string(::getpid()) + ".frrg");
    facerelay::write_rig(f.rig_path, rig);
    written_rig = f.rig_path;

    const facerelay::FaceModel model(facerelay::test::ict_kit());
    const facerelay::Vertices actor =
        facerelay::read_obj_vertices(facerelay::test::ict_kit() / "identities/actor.obj");
    const facerelay::bench::BenchFrames frames =
        facerelay::bench::bench_frames(model, layout, actor);

    auto description = std::make_shared<server::Description>();
    description->source_id = 1;
    description->revision = 1;
    description->source_name = "bench";
    description->units = facerelay::Units::Centimetres;
    for (const facerelay::LayoutMarker& m : layout.markers) {
      description->marker_names.push_back(m.name);
    }
    f.neutral = sample_of(description, frames.neutral,
                          std::vector<std::uint8_t>(frames.neutral.size(), 1), 0);
    for (std::size_t i = 0; i < frames.frames.size(); ++i) {
      f.frames.push_back(sample_of(description, frames.frames[i], frames.validity[i], i + 1));
    }
    return f;
  }();
  return f;
}

/// Keeps the newest frame it was given, as a session's queue would hold it.
class HoldingSubscriber final : public server::Subscriber {
 public:
  void deliver(std::uint32_t, std::shared_ptr<const std::string> frame) override {
    bytes_ += frame->size();
    last_ = std::move(frame);
  }
  std::size_t bytes() const { return bytes_; }

 private:
  std::shared_ptr<const std::string> last_;
  std::size_t bytes_ = 0;
};

void frame_path(benchmark::State& state, std::vector<v1::VertexEncoding> encodings) {
  const Fixture& f = fixture();
  boost::asio::io_context io;
  server::BadInputCounters bad_input;
  server::StageLatencies latencies;
  auto channel = std::make_shared<server::RigChannel>(
      io, 1, "target_a", "bench.rig", "bench", server::load_core_remap_stage(f.rig_path),
      server::RigChannelContext{bad_input, latencies});
  channel->bind(1);
  if (const std::string error = channel->calibrate(*f.neutral); !error.empty()) {
    state.SkipWithError(error.c_str());
    return;
  }
  std::vector<std::shared_ptr<HoldingSubscriber>> subscribers;
  for (const v1::VertexEncoding encoding : encodings) {
    subscribers.push_back(std::make_shared<HoldingSubscriber>());
    server::Subscription subscription;
    subscription.encoding = encoding;
    channel->subscribe(subscribers.back(), subscription);
  }
  std::size_t i = 0;
  for (auto _ : state) {
    channel->post_frame(f.frames[i]);
    io.restart();
    io.poll();
    i = (i + 1) % f.frames.size();
  }
  std::size_t bytes = 0;
  for (const auto& s : subscribers) bytes += s->bytes();
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(static_cast<std::int64_t>(bytes));
  if (channel->frames_applied() != static_cast<std::uint64_t>(state.iterations())) {
    state.SkipWithError("not every frame was applied");
  }
}

void BM_FramePathFloat32(benchmark::State& state) {
  frame_path(state, {v1::VERTEX_ENCODING_FLOAT32});
}
BENCHMARK(BM_FramePathFloat32)->Name("FramePath/float32");

void BM_FramePathDeltaInt16(benchmark::State& state) {
  frame_path(state, {v1::VERTEX_ENCODING_DELTA_INT16});
}
BENCHMARK(BM_FramePathDeltaInt16)->Name("FramePath/delta_int16");

void BM_FramePathBoth(benchmark::State& state) {
  frame_path(state, {v1::VERTEX_ENCODING_FLOAT32, v1::VERTEX_ENCODING_DELTA_INT16});
}
BENCHMARK(BM_FramePathBoth)->Name("FramePath/both");

void BM_StageApply(benchmark::State& state) {
  const Fixture& f = fixture();
  const std::unique_ptr<server::RemapStage> stage = server::load_core_remap_stage(f.rig_path);
  stage->calibrate(f.neutral->positions, f.neutral->validity);
  std::vector<float> out(3 * f.vertex_count);
  std::size_t i = 0;
  for (auto _ : state) {
    stage->apply(f.frames[i]->positions, f.frames[i]->validity, out);
    benchmark::DoNotOptimize(out.data());
    i = (i + 1) % f.frames.size();
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_StageApply)->Name("StageApply");

void BM_MemcpyFrameBytes(benchmark::State& state) {
  const Fixture& f = fixture();
  const std::vector<float> vertices(3 * f.vertex_count, 1.0f);
  for (auto _ : state) {
    auto bytes = std::make_shared<std::string>(vertices.size() * sizeof(float), '\0');
    std::memcpy(bytes->data(), vertices.data(), bytes->size());
    benchmark::DoNotOptimize(bytes->data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_MemcpyFrameBytes)->Name("MemcpyFrameBytes");

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  if (!written_rig.empty()) std::filesystem::remove(written_rig);
  return 0;
}
