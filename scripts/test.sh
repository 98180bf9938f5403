#!/usr/bin/env bash
# Sets up, builds and runs every test: the README's test command, and all that .ci/run calls.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
jobs=$(nproc 2>/dev/null || echo 2)
ctest --test-dir build --output-on-failure -j "$jobs" --timeout 600
# FACERELAY_FUZZ_SECONDS=N: libFuzzer too, N seconds per decoder (scripts/fuzz.sh: a clang
# build in build-fuzz/, as long again as the normal build). ctest's fuzz_replay_* tests
# are the default smoke of the same targets (tests/fuzz/CMakeLists.txt says why).
if [ -n "${FACERELAY_FUZZ_SECONDS:-}" ]; then
  bash scripts/fuzz.sh "$FACERELAY_FUZZ_SECONDS"
fi
