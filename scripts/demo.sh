#!/usr/bin/env bash
# The main job, live: sets up and builds, compiles the bundled ICT rigs (target_a and
# target_b, ict39 layout), starts facerelayd on loopback, replays the bundled Live Link
# Face take alex_rom_3 into it over UDP (through the face kit: the actor's 39 markers
# with head motion, 0.5 mm noise and 2% dropouts, looped), serves the browser viewer
# (clients/viewer/dist, built by setup.sh) on the daemon's HTTP port and prints its
# address, and runs a subscriber that prints, every second, each rig's frame rate, drops
# and end-to-end latency.
#
#   scripts/demo.sh [--duration S]     stop after S seconds; default: run until Ctrl-C
#
# Ctrl-C (or the duration) stops the subscriber, which prints its summary, then the
# replay and the daemon. Everything it writes goes to out/demo/ (FACERELAY_OUT/demo).
set -euo pipefail
cd "$(dirname "$0")/.."

duration=""
while [ $# -gt 0 ]; do
  case "$1" in
    --duration) duration="$2"; shift 2 ;;
    -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "demo.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
done

bash scripts/setup.sh facerelayd facerelay-rig facerelay-replay facerelay-sub
source scripts/common.sh
bin=build/clients
out=${FACERELAY_OUT:-out}/demo
mkdir -p "$out"

# With the kit's expression shapes as the target's example poses: the example correction
# and the expression-aware head fit (core/example_correction.h).
for target in target_a target_b; do
  build_rig "$bin/facerelay-rig" "$out/$target.rig" "$kit/identities/$target.obj" \
    "${ict_examples[@]}"
done

# Ephemeral ports: the daemon prints the ones it got on its first stdout line.
rm -rf "$out/state"
start_daemon "$out/facerelayd.log" --state-directory "$out/state" --rig-directory "$out" \
  --viewer-directory clients/viewer/dist
echo "demo: $listening (log: $out/facerelayd.log)"
echo "demo: the viewer: open http://127.0.0.1:$metrics/ (target_a and target_b side by side)"
echo "demo: Prometheus metrics at http://127.0.0.1:$metrics/metrics"

"$bin/facerelay-replay" --take data/takes/arkit/alex_rom_3.csv --udp "127.0.0.1:$udp" \
  --control "127.0.0.1:$tcp" --register "target_a=$PWD/$out/target_a.rig" \
  --register "target_b=$PWD/$out/target_b.rig" --bind --calibrate-frame 0 \
  --head-motion synthetic --noise-mm 0.5 --dropout-rate 0.02 --loop --quiet \
  >"$out/replay.log" 2>&1 &
pids+=("$!")

sub_args=(--connect "127.0.0.1:$tcp" --rig target_a --rig target_b --wait 10
  --json "$out/subscriber.json")
[ -n "$duration" ] && sub_args+=(--duration "$duration")
echo "demo: subscribing to target_a and target_b; Ctrl-C stops"
"$bin/facerelay-sub" "${sub_args[@]}" || true
echo "demo: summary in $out/subscriber.json"
