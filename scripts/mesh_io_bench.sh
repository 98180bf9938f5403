#!/usr/bin/env bash
# build --mesh from OBJ against GLB, measured (not a test): the ICT head target_a built
# with ict39 from its OBJ (with the kit's UVs and parts, --drawable-from) and from the GLB
# that `facerelay-rig export` writes of that rig (the same vertices, UVs and parts, in
# metres), alternately, N times each on the same machine in the same run. Prints the
# exported GLB's size (export's "file" line), and per source the median wall time of the
# whole command and the medians of build's own "io time read" and "build time" lines,
# then the ratio GLB / OBJ of the medians.
#
#   scripts/mesh_io_bench.sh [--runs N] [--examples]   (N: 5; --examples: the rig carries
#                                                      the kit's 53 shapes as morph targets)
#
# Environment: FACERELAY_OUT (default out; writes FACERELAY_OUT/mesh_io_bench), FACERELAY_BUILD
# (default build, built with scripts/setup.sh; another folder is built with cmake --build).
set -euo pipefail
cd "$(dirname "$0")/.."

runs=5
examples=0
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs="$2"; shift 2 ;;
    --examples) examples=1; shift ;;
    -h|--help) sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "mesh_io_bench.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
done

build=${FACERELAY_BUILD:-build}
if [ "$build" = build ]; then
  bash scripts/setup.sh facerelay-rig
else
  cmake --build "$build" --target facerelay-rig -j 2 >/dev/null
fi
source scripts/common.sh
tool=$build/clients/facerelay-rig
out=${FACERELAY_OUT:-out}/mesh_io_bench
mkdir -p "$out"
extra=()
[ "$examples" -eq 0 ] || extra=("${ict_examples[@]}")

"$tool" build --mesh "$kit/identities/target_a.obj" --layout "$layout" --out "$out/obj.rig" \
  "${ict_drawable[@]}" "${extra[@]}" >/dev/null
"$tool" export --rig "$out/obj.rig" --gltf "$out/target_a.glb" | tee "$out/export.txt"

# median of the numbers on stdin
median() { sort -g | awk '{ a[NR] = $1 } END { print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }
: >"$out/obj.tsv"
: >"$out/glb.tsv"
for ((i = 0; i < runs; ++i)); do
  for source in obj glb; do
    if [ "$source" = obj ]; then
      args=(--mesh "$kit/identities/target_a.obj" "${ict_drawable[@]}")
    else
      args=(--mesh "$out/target_a.glb")
    fi
    start=$(date +%s.%N)
    "$tool" build "${args[@]}" --layout "$layout" --out "$out/$source.rig" >"$out/$source.txt"
    end=$(date +%s.%N)
    read_s=$(sed -n 's/.*io time *read \([0-9.]*\) s.*/\1/p' "$out/$source.txt")
    build_s=$(sed -n 's/.*build time *\([0-9.]*\) s.*/\1/p' "$out/$source.txt")
    echo "$(awk -v a="$start" -v b="$end" 'BEGIN { print b - a }') $read_s $build_s" >>"$out/$source.tsv"
  done
done
for source in obj glb; do
  wall=$(cut -d' ' -f1 "$out/$source.tsv" | median)
  read_s=$(cut -d' ' -f2 "$out/$source.tsv" | median)
  build_s=$(cut -d' ' -f3 "$out/$source.tsv" | median)
  printf '%s  median of %d: command %.3f s, io time read %.3f s, build time %.3f s\n' \
    "$source" "$runs" "$wall" "$read_s" "$build_s"
  eval "${source}_wall=$wall ${source}_read=$read_s"
done
awk -v gw="$glb_wall" -v ow="$obj_wall" -v gr="$glb_read" -v or="$obj_read" \
  'BEGIN { printf "glb / obj: command %.2f, read %.2f\n", gw / ow, gr / or }'
