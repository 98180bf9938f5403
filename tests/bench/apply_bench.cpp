// Google Benchmark: the per-frame runtime on the full ICT head rig (target_a, ict39,
// ict_rig_build_options(): 26,719 vertices with eyes, teeth and lashes). SPEC.md's apply
// target: at least 10,000 frames per second on one core, and within 2× of a plain memcpy
// of the bytes the kernel touches, measured in the same run.
//
//   Remapper/identity          Remapper::apply, R = I, output in the head frame
//   Remapper/eq6_head_pose     Remapper::apply, eq. (6) and the head pose applied
//   Remapper/identity_head_pose, Remapper/eq6   the two options one at a time
//   CompiledWeights            the kernel Remapper runs (CompiledWeights::apply: the
//                              rig's W compiled into constant, copy and SELL-8 runs, the
//                              slices in groups that share their keys)
//   MemcpyCompiledTouchedBytes memcpy of half of CompiledWeights::touched_bytes() (its
//                              run, slice and group tables, keys and padded weights, the
//                              slices' and copies' rest positions, copy sources, the
//                              constant rows' rest and the earlier outputs it reads, the
//                              motion, the output it writes), so it reads and writes that
//                              many bytes in all: SPEC.md's "same bytes the kernel must touch"
//   ApplyWeights               the CSR reference kernel alone (apply_weights)
//   MemcpyTouchedBytes         memcpy of half the bytes apply_weights touches (rest floats
//                              read + output floats written + W's offsets, keys and
//                              weights read), so it reads and writes that many bytes in all
//   MemcpyReadAndWrite         rest → output and W's arrays → a scratch buffer: every
//                              byte the kernel reads, read and written once
//   ReadRig                    read_rig of the ICT rig's file
//
// Frames cycle through 32 precomputed ones: the actor's markers under jawOpen and a few
// other expressions at random weights, moved by a random head pose, one marker dropped
// in every fourth frame.

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "bench_support.h"
#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/remapper.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "core/rig_file.h"
#include "core/weight_matrix.h"
#include "test_data.h"

namespace {

using facerelay::Rig;

std::filesystem::path written_rig;  ///< the fixture's rig file, removed at exit

struct Fixture {
  std::shared_ptr<const Rig> rig;
  std::filesystem::path rig_path;
  facerelay::bench::BenchFrames frames;

  std::size_t kernel_bytes() const {
    const facerelay::WeightMatrix& W = rig->W;
    return 2 * rig->rest.size() * sizeof(float) + W.row_offsets.size() * sizeof(std::uint32_t) +
           W.key.size() * sizeof(std::uint16_t) + W.weight.size() * sizeof(float);
  }
};

const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture f;
    const facerelay::PolygonMesh target =
        facerelay::read_obj(facerelay::test::ict_kit() / "identities/target_a.obj");
    const facerelay::MarkerLayout layout =
        facerelay::read_marker_layout(facerelay::test::ict_kit() / "markers/ict39.json");
    const facerelay::BuildResult build =
        facerelay::build_weights(target, layout, facerelay::ict_rig_build_options());
    f.rig = std::make_shared<const Rig>(facerelay::make_rig(target, layout, build, "target_a"));
    f.rig_path = std::filesystem::temp_directory_path() /
                 ("facerelay_apply_bench_" + std::to_string(::getpid()) + ".frrg");
    facerelay::write_rig(f.rig_path, *f.rig);
    written_rig = f.rig_path;

    const facerelay::FaceModel model(facerelay::test::ict_kit());
    const facerelay::Vertices actor =
        facerelay::read_obj_vertices(facerelay::test::ict_kit() / "identities/actor.obj");
    f.frames = facerelay::bench::bench_frames(model, layout, actor);
    return f;
  }();
  return f;
}

void remapper_apply(benchmark::State& state, facerelay::Retarget retarget, bool apply_head_pose) {
  const Fixture& f = fixture();
  facerelay::RemapperOptions options;
  options.retarget = retarget;
  options.apply_head_pose = apply_head_pose;
  facerelay::bench::apply_frames(state, f.rig, options, f.frames);
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * f.kernel_bytes()));
  state.counters["vertices"] = static_cast<double>(f.rig->vertex_count);
  state.counters["nonzeros"] = static_cast<double>(f.rig->W.nonzeros());
}

void BM_RemapperIdentity(benchmark::State& state) {
  remapper_apply(state, facerelay::Retarget::identity, false);
}
BENCHMARK(BM_RemapperIdentity)->Name("Remapper/identity");

void BM_RemapperEq6HeadPose(benchmark::State& state) {
  remapper_apply(state, facerelay::Retarget::eq6, true);
}
BENCHMARK(BM_RemapperEq6HeadPose)->Name("Remapper/eq6_head_pose");

void BM_RemapperIdentityHeadPose(benchmark::State& state) {
  remapper_apply(state, facerelay::Retarget::identity, true);
}
BENCHMARK(BM_RemapperIdentityHeadPose)->Name("Remapper/identity_head_pose");

void BM_RemapperEq6(benchmark::State& state) {
  remapper_apply(state, facerelay::Retarget::eq6, false);
}
BENCHMARK(BM_RemapperEq6)->Name("Remapper/eq6");

void BM_CompiledWeights(benchmark::State& state) {
  const Fixture& f = fixture();
  const facerelay::CompiledWeights compiled(f.rig->W, f.rig->rest);
  std::vector<float> motion(3 * f.rig->marker_count(), 0.1f);
  std::vector<float> out(f.rig->rest.size());
  for (auto _ : state) {
    compiled.apply(motion, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  const facerelay::CompiledWeights::Stats s = compiled.stats();
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * compiled.touched_bytes()));
  state.counters["touched_bytes"] = static_cast<double>(compiled.touched_bytes());
  state.counters["avx2_fma"] = compiled.isa() == facerelay::KernelIsa::avx2_fma ? 1 : 0;
  state.counters["compute_vertices"] = s.compute_vertices;
  state.counters["constant_vertices"] = s.constant_vertices;
  state.counters["copy_vertices"] = s.copy_vertices;
  state.counters["slice_keys"] = s.slice_keys;
  state.counters["groups"] = s.groups;
}
BENCHMARK(BM_CompiledWeights)->Name("CompiledWeights");

void BM_CompiledWeightsGeneric(benchmark::State& state) {
  const Fixture& f = fixture();
  const facerelay::CompiledWeights compiled(f.rig->W, f.rig->rest, facerelay::KernelIsa::generic);
  std::vector<float> motion(3 * f.rig->marker_count(), 0.1f);
  std::vector<float> out(f.rig->rest.size());
  for (auto _ : state) {
    compiled.apply(motion, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * compiled.touched_bytes()));
}
BENCHMARK(BM_CompiledWeightsGeneric)->Name("CompiledWeights/generic");

void BM_MemcpyCompiledTouchedBytes(benchmark::State& state) {
  const Fixture& f = fixture();
  const facerelay::CompiledWeights compiled(f.rig->W, f.rig->rest);
  facerelay::bench::memcpy_half(state, compiled.touched_bytes());
}
BENCHMARK(BM_MemcpyCompiledTouchedBytes)->Name("MemcpyCompiledTouchedBytes");

void BM_ApplyWeights(benchmark::State& state) {
  const Fixture& f = fixture();
  std::vector<float> motion(3 * f.rig->marker_count(), 0.1f);
  std::vector<float> out(f.rig->rest.size());
  for (auto _ : state) {
    facerelay::apply_weights(f.rig->W, f.rig->rest, motion, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * f.kernel_bytes()));
}
BENCHMARK(BM_ApplyWeights)->Name("ApplyWeights");

void BM_MemcpyTouchedBytes(benchmark::State& state) {
  facerelay::bench::memcpy_half(state, fixture().kernel_bytes());
}
BENCHMARK(BM_MemcpyTouchedBytes)->Name("MemcpyTouchedBytes");

void BM_MemcpyReadAndWrite(benchmark::State& state) {
  const Fixture& f = fixture();
  const facerelay::WeightMatrix& W = f.rig->W;
  std::vector<float> out(f.rig->rest.size());
  const std::size_t offsets = W.row_offsets.size() * sizeof(std::uint32_t);
  const std::size_t keys = W.key.size() * sizeof(std::uint16_t);
  const std::size_t weights = W.weight.size() * sizeof(float);
  std::vector<char> scratch(offsets + keys + weights);
  for (auto _ : state) {
    std::memcpy(out.data(), f.rig->rest.data(), out.size() * sizeof(float));
    std::memcpy(scratch.data(), W.row_offsets.data(), offsets);
    std::memcpy(scratch.data() + offsets, W.key.data(), keys);
    std::memcpy(scratch.data() + offsets + keys, W.weight.data(), weights);
    benchmark::DoNotOptimize(out.data());
    benchmark::DoNotOptimize(scratch.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_MemcpyReadAndWrite)->Name("MemcpyReadAndWrite");

void BM_ReadRig(benchmark::State& state) {
  const Fixture& f = fixture();
  for (auto _ : state) {
    Rig rig = facerelay::read_rig(f.rig_path);
    benchmark::DoNotOptimize(rig.rest.data());
  }
  state.counters["file_bytes"] = static_cast<double>(std::filesystem::file_size(f.rig_path));
}
BENCHMARK(BM_ReadRig)->Name("ReadRig")->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::error_code ec;
  if (!written_rig.empty()) std::filesystem::remove(written_rig, ec);
  return 0;
}
