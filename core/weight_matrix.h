#pragma once
// The compiled form of a rig's interpolation: every step after the marker motion is
// linear (eq. (4) barycentric weights, eq. (5) band falloff, the lip masks, the
// smoothing of eq. (1) and the sub-meshes that follow the skin), so they fold into one
// sparse #V by #K matrix W. A frame is then `v = rest + W · m1`, with m1 the #K by 3
// retargeted key-point motions (eq. (6)).

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace facerelay {

/// W in compressed sparse rows with float weights: the layout the per-frame kernel
/// reads once, front to back. Row v holds the key points that move vertex v.
struct WeightMatrix {
  std::uint32_t rows = 0;                     ///< #V, the rig's vertex count
  std::uint32_t cols = 0;                     ///< #K, the key-point count
  std::vector<std::uint32_t> row_offsets{0};  ///< #V + 1
  std::vector<std::uint16_t> key;             ///< column (key point) of each entry
  std::vector<float> weight;                  ///< value of each entry

  std::size_t nonzeros() const { return weight.size(); }
  friend bool operator==(const WeightMatrix&, const WeightMatrix&) = default;
};

/// Compiles a sparse matrix into the kernel's form, dropping entries with
/// |w| < `drop_below`.
/// \throw InvalidInputError when W has more than 65,535 columns.
WeightMatrix weight_matrix(const Eigen::SparseMatrix<double, Eigen::RowMajor>& W,
                           double drop_below = 1e-7);

/// The same matrix back in Eigen's sparse form (tests, offline tools).
Eigen::SparseMatrix<double, Eigen::RowMajor> to_sparse(const WeightMatrix& W);

/// The per-frame kernel: `out[v] = rest[v] + Σ_k W(v, k) · motion[k]` for every vertex.
/// `rest` and `out` are #V by 3 floats, vertex after vertex; `motion` is #K by 3.
/// No allocation, no branches on configuration; deterministic (fixed summation order).
/// \pre rest.size() == out.size() == 3 · W.rows, motion.size() == 3 · W.cols.
void apply_weights(const WeightMatrix& W, std::span<const float> rest,
                   std::span<const float> motion, std::span<float> out);

/// Which instruction set CompiledWeights::apply runs on.
enum class KernelIsa : std::uint8_t {
  best,      ///< avx2_fma when the CPU has AVX2 and FMA (checked at run time), else generic
  generic,   ///< portable C++ (SSE2 on x86-64): multiply, then add
  avx2_fma,  ///< AVX2 with fused multiply-add (x86-64 only; falls back to generic elsewhere)
};

/// The per-frame kernel's fast form of `out = rest + W · motion`, derived from the
/// canonical CSR WeightMatrix and the rest positions once, when a rig is loaded (never
/// stored in a rig file, never made per frame). The vertices are cut into runs, in
/// vertex order, of one kind each:
///
///   - compute: slices of 8 consecutive vertices (SELL-8 without σ-sorting, since the
///     output order is fixed), run in groups of 1 to 4 slices with nearly the same key
///     points (anywhere in the mesh: each slice writes only its own vertices). A group
///     holds the sorted union of its rows' key points, and for each of those keys 8
///     weights per slice contiguously (zero where a row lacks the key), so one vector
///     load feeds 8 lanes and one broadcast of a key's motion feeds every slice of the
///     group (the broadcasts, not the multiplies, bound the AVX2 kernel). Three
///     accumulators (x, y, z) per slice start at its rest positions (stored per slice,
///     8 x, 8 y, 8 z) and take `w · broadcast(motion[key])` per key (groups of one or
///     two slices: two keys per step into two sets, summed at the end); they are then
///     transposed to x y z per vertex and stored. Slices are grouped greedily, largest
///     key sets first, where the broadcasts a partner shares save more than its extra
///     zero weights cost; groups run in order of size and key count, so the key loop's
///     trip count repeats;
///   - constant: every row is empty, or the same single key with the same weight (the
///     teeth, gums and eyeballs of the ICT head): `out = rest + w · motion[key]` (or a
///     copy of the rest) streamed 8 vertices at a time;
///   - copy: every row equals the row of an earlier vertex `s` (sockets and lashes
///     follow their nearest skin vertex): `out[v] = rest[v] + (out[s] − rest[s])`, so
///     zero motion gives the rest position bit for bit, as on every other run; each
///     copy's two rest positions are stored together, in copy order.
///
/// Runs shorter than 8 vertices of the constant or copy kind are folded into compute.
///
/// Numerics: compute rows add their group's keys to the rest position in ascending key
/// order (generic, as apply_weights does) or with FMA as two interleaved partial sums, one
/// from the rest position and one from zero, added at the end (groups of one or two
/// slices), or one from the rest position (larger groups) (avx2_fma); a zero weight adds
/// an exact zero. Constant rows round exactly as apply_weights does. Against the exact
/// (double) value, every coordinate is within
/// `(n_v + 4) · 2⁻²⁴ · (|rest[v]| + |rest[s]| + |rest[v] − rest[s]| + Σ_k |W(v,k)| |motion[k]|)`
/// (n_v the row's entries, s the copied row's vertex, s = v for other rows), which is
/// the float rounding bound of the CSR kernel with room for the copy's two extra
/// additions. The result is deterministic: the same inputs give the same bytes on the
/// same machine and path (generic and avx2_fma may differ in the last bits).
class CompiledWeights {
 public:
  CompiledWeights() = default;
  /// Compiles W for the rest positions `rest` (3·#V floats, x y z per vertex).
  /// \throw InvalidInputError when rest.size() != 3 · W.rows or W is malformed
  ///        (row offsets not increasing, a key not below W.cols).
  CompiledWeights(const WeightMatrix& W, std::span<const float> rest,
                  KernelIsa isa = KernelIsa::best);

  /// `out[v] = rest[v] + Σ_k W(v, k) · motion[k]` for every vertex (see the class
  /// comment). No allocation, no locks; safe to call concurrently on one object.
  /// \pre motion.size() == 3 · cols(), out.size() == 3 · rows(), every motion finite
  ///      (a non-finite motion may spread to the other rows of its slice: the padding's
  ///      zero weights multiply it too); `out` does not overlap the object's data.
  void apply(std::span<const float> motion, std::span<float> out) const;

  std::uint32_t rows() const { return rows_; }
  std::uint32_t cols() const { return cols_; }
  /// The path apply runs on (never KernelIsa::best).
  KernelIsa isa() const { return isa_; }

  /// Bytes one apply reads and writes: the compiled arrays it reads (run table, slice
  /// and group tables, keys, padded weights, the compute slices' rest positions, copy
  /// sources and their rest positions), the constant rows' rest positions, the earlier
  /// outputs the copies read, the motion, and the output it writes. Padding counts. The
  /// figure a memcpy baseline should move (half read, half written).
  std::size_t touched_bytes() const;

  /// Counts per kind, for tests and benchmarks.
  struct Stats {
    std::uint32_t compute_vertices = 0;
    std::uint32_t constant_vertices = 0;
    std::uint32_t copy_vertices = 0;
    std::uint32_t slices = 0;
    std::uint32_t groups = 0;      ///< groups of slices that share one key list
    std::uint32_t slice_keys = 0;  ///< Σ over slices of its group's key count (8 weights each)
    std::uint32_t runs = 0;
  };
  Stats stats() const;

  enum class RunKind : std::uint8_t { compute, constant, copy };
  struct Run {
    RunKind kind = RunKind::compute;
    std::uint16_t key = 0;    ///< constant: the key (unused when weight is 0)
    std::uint32_t first = 0;  ///< first vertex
    std::uint32_t count = 0;  ///< vertices
    std::uint32_t index = 0;  ///< copy: first copy entry
    float weight = 0.0f;      ///< constant: the weight, 0 for a copy of the rest
  };

 private:
  std::uint32_t rows_ = 0;
  std::uint32_t cols_ = 0;
  KernelIsa isa_ = KernelIsa::generic;
  std::vector<float> rest_;  ///< 3·#V: the rest positions (read for the constant rows)
  std::vector<Run> runs_;    ///< in vertex order, covering 0 … #V − 1
  std::vector<std::uint32_t> slice_first_;  ///< #slices: first vertex, a group's slices in a row
  std::vector<std::uint8_t> slice_lanes_;   ///< #slices: vertices, 8 but at a run's end
  std::vector<std::uint8_t> group_size_;    ///< #groups: its slices, 1 … 4 (groups by size, keys)
  std::vector<std::uint32_t> group_begin_;  ///< #groups + 1 offsets into slice_key_
  std::vector<std::uint16_t> slice_key_;    ///< each group's keys (its slices' union), ascending
  std::vector<float> slice_weight_;         ///< per group key, 8 per slice: lane l = row first + l
  std::vector<float> slice_rest_;  ///< 24 per slice: rest x, y, z of its 8 lanes (0 past its end)
  std::vector<std::uint32_t> copy_source_;  ///< #copies: the vertex whose motion is copied
  std::vector<float> copy_rest_;  ///< 8 per copy: its rest x y z, 0, its source's rest x y z, 0
};

}  // namespace facerelay
