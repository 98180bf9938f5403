// Google Benchmark: the spherical parameterization (step 1 of the method) on the ICT
// face and head (11,252 vertices), the same surface midpoint-subdivided twice (180,002
// vertices) and a subdivided cube of 200,936 vertices. SPEC.md's rig-build target: under
// 1 s for the ICT head, under 15 s for a 200k-vertex mesh. Counters: iterations used,
// final residual, folded triangles (0, or the run throws).

#include <benchmark/benchmark.h>

#include <map>
#include <tuple>
#include <utility>
#include <vector>

#include "core/mesh_topology.h"
#include "core/obj.h"
#include "core/spherical_parameterization.h"
#include "core/surface_preparation.h"
#include "test_data.h"
#include "test_meshes.h"

namespace {

using facerelay::Triangles;
using facerelay::Vertices;

using facerelay::test::subdivided_cube;
using facerelay::test::TriangleMesh;

// Every triangle into four at its edge midpoints (flat: the geometry does not change).
TriangleMesh midpoint_subdivision(const TriangleMesh& mesh) {
  std::map<std::pair<int, int>, int> midpoint;
  std::vector<Eigen::RowVector3d> points;
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) points.push_back(mesh.V.row(i));
  auto middle = [&](int a, int b) {
    auto key = std::minmax(a, b);
    auto it = midpoint.find(key);
    if (it != midpoint.end()) return it->second;
    points.push_back((points[a] + points[b]) / 2.0);
    return midpoint[key] = static_cast<int>(points.size()) - 1;
  };
  TriangleMesh result;
  result.F.resize(4 * mesh.F.rows(), 3);
  for (Eigen::Index t = 0; t < mesh.F.rows(); ++t) {
    const int a = mesh.F(t, 0), b = mesh.F(t, 1), c = mesh.F(t, 2);
    const int ab = middle(a, b), bc = middle(b, c), ca = middle(c, a);
    result.F.row(4 * t) << a, ab, ca;
    result.F.row(4 * t + 1) << ab, b, bc;
    result.F.row(4 * t + 2) << ca, bc, c;
    result.F.row(4 * t + 3) << ab, bc, ca;
  }
  result.V.resize(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t i = 0; i < points.size(); ++i)
    result.V.row(static_cast<Eigen::Index>(i)) = points[i];
  return result;
}

// The ICT face and head with the mouth and eye sockets left out, four holes capped.
const TriangleMesh& ict_face_and_head() {
  static const TriangleMesh mesh = [] {
    const facerelay::PolygonMesh head =
        facerelay::read_obj(facerelay::test::ict_kit() / "generic_neutral_mesh.obj");
    facerelay::SurfacePreparationOptions options;
    for (int v = 11248; v <= 14061; ++v) options.excluded_vertices.push_back(v);
    const std::vector<int> markers{348, 1643, 2589, 971};
    facerelay::PreparedSurface surface = facerelay::prepare_surface(head, markers, options);
    return TriangleMesh{surface.V, surface.F};
  }();
  return mesh;
}

void run(benchmark::State& state, const TriangleMesh& mesh,
         const facerelay::SphericalParameterizationOptions& options) {
  facerelay::SphericalParameterization result;
  for (auto _ : state) {
    result = facerelay::spherical_parameterization(mesh.V, mesh.F, options);
    benchmark::DoNotOptimize(result.sphere.data());
  }
  state.counters["vertices"] = static_cast<double>(mesh.V.rows());
  state.counters["iterations"] = result.sweeps;
  state.counters["residual"] = result.residual;
  state.counters["folded"] = result.folded;
}

void BM_IctFaceAndHead(benchmark::State& state) { run(state, ict_face_and_head(), {}); }

void BM_IctFaceAndHeadSubdivided180k(benchmark::State& state) {
  static const TriangleMesh mesh = midpoint_subdivision(midpoint_subdivision(ict_face_and_head()));
  run(state, mesh, {});
}

void BM_Cube200k(benchmark::State& state) {
  static const TriangleMesh mesh = subdivided_cube(183);
  run(state, mesh, {});
}

void BM_IctFaceAndHeadGaussSeidel(benchmark::State& state) {
  facerelay::SphericalParameterizationOptions options;
  options.solver = facerelay::SphericalSolver::gauss_seidel;
  options.relaxation = 1.9;
  run(state, ict_face_and_head(), options);
}

}  // namespace

BENCHMARK(BM_IctFaceAndHead)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_IctFaceAndHeadSubdivided180k)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_Cube200k)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_IctFaceAndHeadGaussSeidel)->Unit(benchmark::kMillisecond)->Iterations(1);

BENCHMARK_MAIN();
