#!/usr/bin/env bash
# Builds and tests with the sanitizers, each in a build folder of its own.
#   scripts/sanitize.sh [asan|tsan|all]   (default all)
# asan: AddressSanitizer + UndefinedBehaviorSanitizer, build-asan/, the whole CTest suite
#       (unit, daemon, client, integration and fuzz-replay tests).
# tsan: ThreadSanitizer, build-tsan/, the daemon's tests (the server_* executables, picked
#       by their CTest labels; all but server_rig_mesh_test).
# Installs clang and the project's packages when missing (setup.sh --packages-only).
# Both use clang at -O1 with line tables; a sanitizer report fails its test (exit code),
# and an undefined behaviour stops the test like a crash (-fno-sanitize-recover).
# Expect long builds: about twice a normal build's time each on two cores.
set -euo pipefail
cd "$(dirname "$0")/.."

mode=${1:-all}
case "$mode" in
  asan | tsan | all) ;;
  *) echo "usage: scripts/sanitize.sh [asan|tsan|all]" >&2; exit 2 ;;
esac

bash scripts/setup.sh --packages-only clang libclang-rt-14-dev
jobs=$(nproc 2>/dev/null || echo 2)
common="-O1 -gline-tables-only -fno-omit-frame-pointer"

# configure DIR FLAGS: a clang build of everything but the benchmarks.
configure() {
  CC=clang CXX=clang++ cmake -S . -B "$1" -G Ninja -DCMAKE_BUILD_TYPE=None \
    -DCMAKE_CXX_FLAGS="$2" -DFACERELAY_BUILD_BENCHMARKS=OFF >/dev/null
}

status=0
if [ "$mode" = asan ] || [ "$mode" = all ]; then
  configure build-asan "$common -fsanitize=address,undefined -fno-sanitize-recover=undefined"
  cmake --build build-asan -j "$jobs"
  echo "sanitize: asan+ubsan, the whole suite"
  ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:strict_string_checks=1} \
    UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1} \
    ctest --test-dir build-asan --output-on-failure -j "$jobs" --timeout 1800 || status=1
fi
if [ "$mode" = tsan ] || [ "$mode" = all ]; then
  configure build-tsan "$common -fsanitize=thread"
  # Every daemon test but server_rig_mesh_test (it needs the client library and
  # facerelay-sub built too); the threaded ones are daemon, hardening, control_access,
  # rig_channel, websocket and marker_forwarder.
  server_tests=(server_options_test server_daemon_test server_hardening_test
                server_control_access_test server_core_remap_stage_test
                server_registry_store_test server_rig_channel_test server_websocket_test
                server_marker_forwarder_test server_static_files_test
                server_flow_control_test server_protobuf_log_test server_natnet_client_test
                server_live_link_face_test)
  cmake --build build-tsan -j "$jobs" --target "${server_tests[@]}"
  echo "sanitize: tsan, the daemon's tests"
  label_regex="^($(IFS='|'; echo "${server_tests[*]}"))\$"
  TSAN_OPTIONS=${TSAN_OPTIONS:-second_deadlock_stack=1} \
    ctest --test-dir build-tsan --output-on-failure -j "$jobs" --timeout 1800 \
    -L "$label_regex" || status=1
fi
exit "$status"
