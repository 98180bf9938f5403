#!/usr/bin/env bash
# Live Link Face on loopback: a CSV take played as the iPhone app streams it
# (facerelay-replay --live-link-face: one UDP datagram per row, the take's pacing) into
# facerelayd's Live Link Face port, which makes the kit actor's markers of each datagram;
# two full-head ICT rigs (target_a, target_b) bound to the device's source and calibrated
# on row 0, one facerelay-sub subscribed to both. By default the 60 Hz take
# MySlate_3_iPhone_60hz.csv, looped.
#
#   scripts/live_link_face.sh [--seconds S] [--take FILE.csv]   defaults: 20, the 60 Hz take
#
# Prints datagrams sent, the subscriber's summary (per rig: frames, gaps, latency p50/p99/
# p99.9 from the datagram's arrival at the daemon, its capture time, to the vertex buffer
# decoded by facerelay-sub), frames received by the daemon's source, and the daemon's
# drops and mean stage latencies (live_link_face: arrival to the frame handed to ingest).
#
# Environment: FACERELAY_OUT (default out; output in FACERELAY_OUT/live_link_face),
# FACERELAY_BUILD (default build; built with scripts/setup.sh when it is build).
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=20
take=data/takes/arkit/MySlate_3_iPhone_60hz.csv
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --take) take="$2"; shift 2 ;;
    -h|--help) sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "live_link_face.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
done

build=${FACERELAY_BUILD:-build}
source scripts/common.sh
build_tools facerelayd facerelay-rig facerelay-replay facerelay-sub
bin=$build/clients
out=$(absolute "${FACERELAY_OUT:-out}/live_link_face")
mkdir -p "$out"

rigs=(target_a target_b)
for r in "${rigs[@]}"; do
  build_rig "$bin/facerelay-rig" "$out/$r.rig" "$kit/identities/$r.obj" >/dev/null
done
start_daemon "$out/facerelayd.log" --rig-directory "$out" --live-link-face-port 0 \
  --face-kit-directory "$kit"
llf=${listening#*live_link_face=}; llf=${llf%% *}

register=()
for r in "${rigs[@]}"; do register+=(--register "$r=$out/$r.rig"); done
"$bin/facerelay-sub" --connect "127.0.0.1:$tcp" --rig target_a --rig target_b --wait 20 \
  --duration "$seconds" --quiet --name live-link-face-sub --json "$out/subscriber.json" \
  >"$out/subscriber.txt" 2>&1 &
sub=$!
pids+=("$sub")
"$bin/facerelay-replay" --take "$take" --live-link-face "127.0.0.1:$llf" \
  --control "127.0.0.1:$tcp" "${register[@]}" --bind --calibrate-frame 0 --loop \
  >"$out/replay.txt" 2>&1 &
replay=$!
pids+=("$replay")

wait "$sub" || true
kill -INT "$replay" 2>/dev/null || true
wait "$replay" || true
echo "== facerelay-replay --live-link-face $take"
grep 'sent' "$out/replay.txt" || cat "$out/replay.txt"
echo "== facerelay-sub ($seconds s)"
cat "$out/subscriber.txt"
echo "== the daemon (http://127.0.0.1:$metrics/metrics)"
exec 3<>"/dev/tcp/127.0.0.1/$metrics"
printf 'GET /metrics HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n' >&3
cat <&3 >"$out/metrics.txt"
exec 3<&-
grep -E '^facerelay_(marker_frames_received_total|live_link_face_|vertex_frames_total)' \
  "$out/metrics.txt" || true
grep -E '^facerelay_drops_total' "$out/metrics.txt" | grep -v ' 0$' || echo "no drops"
awk '/^facerelay_stage_latency_seconds_(sum|count)/ {
       match($0, /stage="[a-z_]+"/); stage = substr($0, RSTART + 7, RLENGTH - 8)
       if ($0 ~ /_sum/) sum[stage] = $2; else count[stage] = $2 }
     END { for (s in sum) if (count[s] > 0)
             printf "stage %-14s mean %8.1f us over %d\n", s, 1e6 * sum[s] / count[s], count[s] }' \
  "$out/metrics.txt"
