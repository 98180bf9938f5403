#!/usr/bin/env bash
# Fuzzes every decoder of outside bytes (tests/fuzz/fuzz_*.cpp) with libFuzzer.
#   scripts/fuzz.sh [SECONDS] [TARGET...]
# Installs clang and the project's packages when missing (setup.sh --packages-only),
# builds with clang into build-fuzz/ (AddressSanitizer, UndefinedBehaviorSanitizer and
# libFuzzer's coverage on all the project's code), writes the seed corpus from data/
# (fuzz_seeds), then runs each target SECONDS seconds (default 60), one after another, on
# its own growing corpus build-fuzz/corpus/<target>/ beside the seeds. Prints per target
# the seconds run, the executions and the crashes found (crash, leak, timeout or
# out-of-memory inputs, kept in build-fuzz/artifacts/<target>/; replay one with
# `build-fuzz/tests/fuzz/fuzz_<target> FILE`). Exits 1 when a target found any.
# The test command's smoke is the seed-corpus replay in ctest (tests/fuzz/CMakeLists.txt);
# FACERELAY_FUZZ_SECONDS=N bash scripts/test.sh also runs this script for N seconds.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=${1:-60}
shift $(( $# > 0 ? 1 : 0 ))
case "$seconds" in
  '' | *[!0-9]* | 0) echo "fuzz.sh: SECONDS must be a whole number >= 1, not '$seconds'" >&2; exit 2 ;;
esac

bash scripts/setup.sh --packages-only clang libclang-rt-14-dev

# -O1 and line tables: fast enough to fuzz, quick to build, stacks with file:line.
# -fno-sanitize-recover: an undefined behaviour stops the run like a crash.
flags="-O1 -gline-tables-only -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined"
flags+=" -fno-sanitize-recover=undefined"
jobs=$(nproc 2>/dev/null || echo 2)
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=None \
  -DCMAKE_CXX_FLAGS="$flags" -DFACERELAY_BUILD_FUZZERS=ON -DFACERELAY_BUILD_BENCHMARKS=OFF \
  >/dev/null
cmake --build build-fuzz -j "$jobs" --target fuzzers

bin=build-fuzz/tests/fuzz
seeds=build-fuzz/seeds
# Rewritten from data/ on every run (a second or two, the rig build included): seeds
# always match the data and the code's formats.
rm -rf "$seeds"
"$bin/fuzz_seeds" "$seeds"

if [ $# -gt 0 ]; then
  targets=("$@")
else
  targets=()
  for seed_dir in "$seeds"/*/; do targets+=("$(basename "$seed_dir")"); done
fi

# Leaks: protobuf's and spdlog's process-lifetime singletons are not leaks of an input.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1}

printf '%-20s %8s %12s %8s\n' target seconds executions crashes
total_crashes=0
for t in "${targets[@]}"; do
  corpus=build-fuzz/corpus/$t
  artifacts=build-fuzz/artifacts/$t
  log=build-fuzz/logs/$t.log
  mkdir -p "$corpus" "$artifacts" "$(dirname "$log")"
  before=$(find "$artifacts" -type f | wc -l)
  # Inputs up to the largest seed (libFuzzer's default caps them at 1 MiB, which would cut
  # the rig seed short), at least 4 KiB.
  max_len=$(find "$seeds/$t" -type f -printf '%s\n' | sort -n | tail -n 1)
  [ "${max_len:-0}" -ge 4096 ] || max_len=4096
  start=$(date +%s)
  # -rss_limit_mb / -malloc_limit_mb: an input that makes a decoder allocate more than
  # 2 GiB is a finding (a hostile length). -timeout: 25 s for one input is a hang.
  "$bin/fuzz_$t" -max_total_time="$seconds" -print_final_stats=1 -timeout=25 -max_len="$max_len" \
    -rss_limit_mb=2048 -malloc_limit_mb=2048 -artifact_prefix="$artifacts/" \
    "$corpus" "$seeds/$t" >"$log" 2>&1 && rc=0 || rc=$?
  elapsed=$(( $(date +%s) - start ))
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  crashes=$(( $(find "$artifacts" -type f | wc -l) - before ))
  # A target that failed without leaving an input (it could not start) counts too.
  [ "$rc" -eq 0 ] || [ "$crashes" -gt 0 ] || crashes=1
  total_crashes=$(( total_crashes + crashes ))
  printf '%-20s %8s %12s %8s\n' "$t" "$elapsed" "${runs:-?}" "$crashes"
  if [ "$crashes" -gt 0 ]; then
    grep -m 3 -E "ERROR|runtime error|SUMMARY" "$log" | sed 's/^/    /' || true
    echo "    inputs in $artifacts/, log $log"
  fi
done
[ "$total_crashes" -eq 0 ]
