#!/usr/bin/env bash
# The browser viewer measured (not a test): headless Chromium (Debian's chromium, software
# GL) drawing 1, 2 and 4 full-head ICT rigs (26,719 vertices each) driven by one source at
# 120 Hz (alex_rom_3 resampled by the face kit, looped). For each count it prints, per rig:
# frames received and drawn per second, bytes per second on the WebSocket, the HUD's
# latency p50/p99 (capture stamp vs the browser's clock: one host here), and beside it
# facerelay-sub's p50/p99 on the same rigs at the same time (TCP, the same encoding), and
# screenshots of the page (960 x 540 pixels), plain and with the heat map.
#
#   scripts/viewer_bench.sh [--seconds S] [--encoding int16|float32] [--in-flight N]
#   defaults: 10, int16, 2 (the viewer's flow control, SubscribeRequest.frames_in_flight;
#   0: none, every frame pushed)
#
# Environment: FACERELAY_OUT (default out; writes FACERELAY_OUT/viewer_bench), FACERELAY_BUILD
# (default build, built with scripts/setup.sh; another folder is built with cmake --build).
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=10
encoding=int16
in_flight=2
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --encoding) encoding="$2"; shift 2 ;;
    --in-flight) in_flight="$2"; shift 2 ;;
    -h|--help) sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "viewer_bench.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
done
case "$encoding" in int16|float32) ;; *) echo "viewer_bench.sh: --encoding int16 or float32" >&2; exit 2 ;; esac

build=${FACERELAY_BUILD:-build}
source scripts/common.sh
build_tools facerelayd facerelay-rig facerelay-replay facerelay-sub
bin=$build/clients
out=$(absolute "${FACERELAY_OUT:-out}/viewer_bench")
mkdir -p "$out"

all=(target_a target_b actor target_a_scaled)
for r in target_a target_b actor; do
  build_rig "$bin/facerelay-rig" "$out/$r.rig" "$kit/identities/$r.obj" "${ict_examples[@]}" >/dev/null
done
build_rig "$bin/facerelay-rig" "$out/target_a_scaled.rig" "$kit/identities/target_a.obj" \
  --scale 1.15,0.9,1.05 "${ict_examples[@]}" >/dev/null

for count in 1 2 4; do
  rigs=("${all[@]:0:$count}")
  start_daemon "$out/facerelayd_$count.log" --rig-directory "$out" --viewer-directory clients/viewer/dist
  register=()
  rig_args=()
  for r in "${rigs[@]}"; do register+=(--register "$r=$out/$r.rig"); rig_args+=(--rig "$r"); done
  "$bin/facerelay-replay" --take data/takes/arkit/alex_rom_3.csv --rate 120 \
    --udp "127.0.0.1:$udp" --control "127.0.0.1:$tcp" "${register[@]}" --bind \
    --calibrate-frame 0 --loop --quiet >"$out/replay_$count.txt" 2>&1 &
  replay=$!
  pids+=("$replay")
  # facerelay-sub over the same window as the browser's (after its warm-up of about 5 s)
  "$bin/facerelay-sub" --connect "127.0.0.1:$tcp" "${rig_args[@]}" --wait 30 \
    --encoding "$encoding" --duration "$((seconds + 8))" --quiet --name viewer-bench-sub \
    --json "$out/sub_$count.json" >"$out/sub_$count.txt" 2>&1 &
  sub=$!
  pids+=("$sub")
  names=$(IFS=,; echo "${rigs[*]}")
  echo "== $count rig(s), 120 Hz input, $encoding, frames in flight $in_flight, $seconds s"
  node clients/viewer/tests/bench.mjs --url "http://127.0.0.1:$metrics/" --rigs "$names" \
    --seconds "$seconds" --encoding "$encoding" --in-flight "$in_flight" --screenshot "$out/viewer_$count.png" \
    --heat-map-screenshot "$out/viewer_${count}_heat_map.png" | tee "$out/viewer_$count.json"
  wait "$sub" || true
  grep 'facerelay-sub: rig' "$out/sub_$count.txt" || cat "$out/sub_$count.txt"
  kill -TERM "$replay" 2>/dev/null || true
  wait "$replay" 2>/dev/null || true
  stop_daemon
done
echo "viewer_bench: JSON and logs in $out"
