#!/usr/bin/env bash
# The viewer in headless Chromium against a real daemon (ctest viewer_browser_test):
#   tests/viewer/browser_test.sh BUILD_DIR OUT_DIR
# Builds target_a and target_b (ict39, no example poses: quick), starts facerelayd on
# ephemeral loopback ports serving clients/viewer/dist, replays frames 1600..1699 of
# alex_rom_3 in a loop (about 0.6 s near neutral, then the jaw opens wide: JawOpen 0.02 ->
# 0.93) calibrated on frame 0, no head motion, and runs clients/viewer/tests/browser_test.mjs,
# which kills the daemon at its end. Screenshots and result.json go to OUT_DIR.
set -euo pipefail
cd "$(dirname "$0")/../.."
[ $# -eq 2 ] || { echo "usage: $0 BUILD_DIR OUT_DIR" >&2; exit 2; }
build=$1
out=$2
source scripts/common.sh
require_browser_page browser_test index.html
rm -rf "$out"
mkdir -p "$out"
rigs=$(absolute "$out")
for target in target_a target_b; do
  build_rig "$build/clients/facerelay-rig" "$out/$target.rig" "$kit/identities/$target.obj" >"$out/$target.build.log"
done
start_daemon "$out/facerelayd.log" --rig-directory "$out" --viewer-directory clients/viewer/dist
"$build/clients/facerelay-replay" --take data/takes/arkit/alex_rom_3.csv --first-frame 1600 \
  --frame-count 100 --loop --calibrate-frame 0 --head-motion none --udp "127.0.0.1:$udp" \
  --control "127.0.0.1:$tcp" --register "target_a=$rigs/target_a.rig" \
  --register "target_b=$rigs/target_b.rig" --bind --quiet >"$out/replay.log" 2>&1 &
pids+=("$!")
node clients/viewer/tests/browser_test.mjs --url "http://127.0.0.1:$metrics/" --out "$out" \
  --daemon-pid "$daemon_PID" --min-fps "${FACERELAY_VIEWER_MIN_FPS:-25}"
