// Google Benchmark: the whole rig build (build_weights, every step) against SPEC.md's
// target: under 1 s for the ICT head on one core, under 15 s for a 200k-vertex mesh.
//
//   BuildWeights/ict_head        target_a.obj as shipped (26,719 vertices, eyes, teeth,
//                                lashes), ict39, ict_rig_build_options()
//   BuildWeights/ict_head_200k   the same head with its skin (vertices 0–11247)
//                                subdivided twice, 194,197 vertices (see subdivided_skin)
//
// One iteration each (a build is seconds); the counters are BuildResult::timings in
// seconds per step (prepare, parameterize, locate, lips, smooth, refine, parts, total),
// the vertex and non-zero counts, the sphere's sweeps and folded triangles.
//
// Run: `build-<dir>/tests/build_bench` (the build is single-threaded; the step timings
// are wall-clock, so run it on an idle machine or compare with the CPU column).

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <utility>
#include <vector>

#include "core/example_correction.h"
#include "core/face_model.h"
#include "core/marker_layout.h"
#include "core/obj.h"
#include "core/rig.h"
#include "core/rig_builder.h"
#include "test_data.h"

namespace {

using facerelay::PolygonMesh;

/// One level of flat quad subdivision of the faces whose corners are all `eligible`: an n-gon
/// becomes n quads (corner, edge midpoint, face centre, edge midpoint), positions are averages, so
/// the surface does not move. Every other face and vertex is kept as is, with its index; new
/// vertices are appended after the existing ones (so the layout's marker vertices and the ICT part
/// ranges keep their meaning). An edge shared by a subdivided face and a kept face would be a
/// T-junction; on the ICT head every such edge lies between the skin and the sockets, which
/// ict_rig_build_options leaves out of the surface.
/// \param eligible     #V flags: the vertices whose faces may be split
/// \param eligible_out the result's flags (the new vertices are eligible), for the next level
PolygonMesh subdivide(const PolygonMesh& mesh, const std::vector<char>& eligible,
                      std::vector<char>& eligible_out) {
  std::vector<Eigen::RowVector3d> points;
  points.reserve(4 * mesh.vertex_count());
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) points.push_back(mesh.V.row(i));
  eligible_out = eligible;
  std::map<std::pair<int, int>, int> midpoint;
  auto add_point = [&](const Eigen::RowVector3d& p) {
    points.push_back(p);
    eligible_out.push_back(1);
    return static_cast<int>(points.size()) - 1;
  };
  auto middle = [&](int a, int b) {
    const std::pair<int, int> key = std::minmax(a, b);
    const auto it = midpoint.find(key);
    if (it != midpoint.end()) return it->second;
    const int m = add_point(
        (points[static_cast<std::size_t>(a)] + points[static_cast<std::size_t>(b)]) / 2.0);
    midpoint.emplace(key, m);
    return m;
  };
  PolygonMesh result;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    const std::span<const int> face = mesh.face(f);
    const bool split = std::all_of(face.begin(), face.end(), [&](int v) {
      return eligible[static_cast<std::size_t>(v)] != 0;
    });
    if (!split) {
      result.add_face(face);
      continue;
    }
    Eigen::RowVector3d centre = Eigen::RowVector3d::Zero();
    for (int v : face) centre += points[static_cast<std::size_t>(v)];
    const int c = add_point(centre / static_cast<double>(face.size()));
    const std::size_t n = face.size();
    for (std::size_t i = 0; i < n; ++i) {
      const int prev = face[(i + n - 1) % n], here = face[i], next = face[(i + 1) % n];
      const int quad[4] = {here, middle(here, next), c, middle(prev, here)};
      result.add_face(quad);
    }
  }
  result.V.resize(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t i = 0; i < points.size(); ++i)
    result.V.row(static_cast<Eigen::Index>(i)) = points[i];
  return result;
}

/// target_a with the skin's faces (all corners in 0–11247) subdivided twice: 194,197
/// vertices, of which 178,726 on the skin; the sockets, teeth, eyes and lashes as
/// shipped, with their original indices.
PolygonMesh subdivided_skin(const PolygonMesh& head) {
  std::vector<char> eligible(head.vertex_count(), 0);
  for (std::size_t v = 0; v < 11248; ++v) eligible[v] = 1;
  std::vector<char> next;
  PolygonMesh once = subdivide(head, eligible, next);
  std::vector<char> last;
  return subdivide(once, next, last);
}

struct Inputs {
  PolygonMesh head;
  PolygonMesh head_200k;
  facerelay::MarkerLayout layout;
};

const Inputs& inputs() {
  static const Inputs in = [] {
    Inputs in;
    in.head = facerelay::read_obj(facerelay::test::ict_kit() / "identities/target_a.obj");
    in.head_200k = subdivided_skin(in.head);
    in.layout = facerelay::read_marker_layout(facerelay::test::ict_kit() / "markers/ict39.json");
    return in;
  }();
  return in;
}

void run(benchmark::State& state, const PolygonMesh& mesh, const char* label) {
  const Inputs& in = inputs();
  const facerelay::RigBuildOptions options = facerelay::ict_rig_build_options();
  facerelay::BuildResult result;
  for (auto _ : state) {
    result = facerelay::build_weights(mesh, in.layout, options);
    benchmark::DoNotOptimize(result.W.valuePtr());
  }
  const facerelay::RigBuildTimings& t = result.timings;
  state.counters["vertices"] = static_cast<double>(mesh.vertex_count());
  state.counters["nonzeros"] = static_cast<double>(result.W.nonZeros());
  state.counters["sweeps"] = result.sphere_iterations;
  state.counters["folded"] = result.folded;
  state.counters["prepare_s"] = t.prepare;
  state.counters["parameterize_s"] = t.parameterize;
  state.counters["locate_s"] = t.locate;
  state.counters["lips_s"] = t.lips;
  state.counters["smooth_s"] = t.smooth;
  state.counters["refine_s"] = t.refine;
  state.counters["parts_s"] = t.parts;
  state.counters["total_s"] = t.total;
  std::printf(
      "%s: %zu vertices, %ld non-zeros, %d sweeps, %d folded; seconds: prepare %.3f, "
      "parameterize %.3f, locate %.3f, lips %.3f, smooth %.3f, refine %.3f, parts %.3f, "
      "total %.3f\n",
      label, mesh.vertex_count(), static_cast<long>(result.W.nonZeros()), result.sphere_iterations,
      result.folded, t.prepare, t.parameterize, t.locate, t.lips, t.smooth, t.refine, t.parts,
      t.total);
}

void BM_IctHead(benchmark::State& state) { run(state, inputs().head, "ict_head"); }
BENCHMARK(BM_IctHead)->Name("BuildWeights/ict_head")->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_IctHead200k(benchmark::State& state) { run(state, inputs().head_200k, "ict_head_200k"); }
BENCHMARK(BM_IctHead200k)
    ->Name("BuildWeights/ict_head_200k")
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

/// The whole shipped rig of the ICT head: build_weights, make_rig, and the example
/// correction fitted on the kit's 53 expression deltas (in memory: the OBJ reading of
/// `facerelay-rig build --examples` is left out).
void BM_IctHeadCorrected(benchmark::State& state) {
  const Inputs& in = inputs();
  const facerelay::FaceModel model(facerelay::test::ict_kit());
  std::vector<facerelay::Vertices> examples;
  for (std::size_t e = 0; e < model.expression_count(); ++e) examples.push_back(model.delta(e));
  const facerelay::RigBuildOptions options = facerelay::ict_rig_build_options();
  double weights_s = 0.0, fit_s = 0.0;
  facerelay::Rig rig;
  for (auto _ : state) {
    const auto start = std::chrono::steady_clock::now();
    const facerelay::BuildResult result = facerelay::build_weights(in.head, in.layout, options);
    rig = facerelay::make_rig(in.head, in.layout, result, "target_a");
    const auto fitted = std::chrono::steady_clock::now();
    rig.correction = facerelay::fit_example_correction(rig.W, rig.marker_vertices, examples);
    const auto end = std::chrono::steady_clock::now();
    weights_s = std::chrono::duration<double>(fitted - start).count();
    fit_s = std::chrono::duration<double>(end - fitted).count();
    benchmark::DoNotOptimize(rig.correction.basis.data());
  }
  state.counters["weights_and_rig_s"] = weights_s;
  state.counters["correction_fit_s"] = fit_s;
  std::printf("ict_head_corrected: weights and rig %.3f s, correction fit %.3f s (%s)\n", weights_s,
              fit_s, facerelay::example_correction_summary(rig.correction).c_str());
}
BENCHMARK(BM_IctHeadCorrected)
    ->Name("BuildRig/ict_head_corrected")
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
