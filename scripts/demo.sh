#!/usr/bin/env bash
# The main job, live: sets up and builds, compiles the bundled ICT rigs (target_a and
# target_b, ict39 layout), starts facerelayd on loopback, replays the bundled Live Link
# Face take alex_rom_3 into it over UDP (through the face kit: the actor's 39 markers
# with head motion, 0.5 mm noise and 2% dropouts, looped) and runs a subscriber that
# prints, every second, each rig's frame rate, drops and end-to-end latency.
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
    -h|--help) sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "demo.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
done

bash scripts/setup.sh facerelayd facerelay-rig facerelay-replay facerelay-sub
bin=build/clients
out=${FACERELAY_OUT:-out}/demo
mkdir -p "$out"

kit=data/ict-facekit
layout=$kit/markers/ict39.json
for target in target_a target_b; do
  rig=$out/$target.rig
  if [ ! -s "$rig" ] || [ "$rig" -ot "$kit/identities/$target.obj" ] ||
     [ "$rig" -ot "$layout" ] || [ "$rig" -ot "$bin/facerelay-rig" ]; then
    # With the kit's expression shapes as the target's example poses: the example
    # correction and the expression-aware head fit (core/example_correction.h).
    "$bin/facerelay-rig" build --mesh "$kit/identities/$target.obj" --layout "$layout" \
      --out "$rig" --examples "$kit/expressions" \
      --examples-neutral "$kit/generic_neutral_mesh.obj"
  fi
done

pids=()
cleanup() {
  trap - EXIT INT TERM
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Ephemeral ports: the daemon prints the ones it got on its first stdout line.
rm -rf "$out/state"
coproc daemon { exec build/server/facerelayd --udp-port 0 --tcp-port 0 --metrics-port 0 \
  --state-directory "$out/state" 2>"$out/facerelayd.log"; }
pids+=("$daemon_PID")
read -r -t 10 listening <&"${daemon[0]}" ||
  { echo "demo.sh: facerelayd did not start; see $out/facerelayd.log" >&2; exit 1; }
echo "demo: $listening (log: $out/facerelayd.log)"
udp=${listening#*udp=}; udp=${udp%% *}
tcp=${listening#*tcp=}; tcp=${tcp%% *}
metrics=${listening#*metrics=}; metrics=${metrics%% *}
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
