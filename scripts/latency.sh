#!/usr/bin/env bash
# End-to-end latency and frame rate on loopback (SPEC.md's latency target): 4 full-head
# ICT rigs (target_a, target_b, actor and target_a scaled by 1.15, 0.9, 1.05; 26,719
# vertices each) driven by one source replayed at 120 Hz over UDP, 2 subscribers each
# (two facerelay-sub connections, each subscribed to all four rigs). Latency is measured
# by facerelay-sub from the frame's capture timestamp to the whole vertex buffer decoded,
# on the same host clock.
#
#   scripts/latency.sh [--seconds S] [--encoding float32|int16]   defaults: 30, float32
#
# Prints each subscriber's summary (per rig: frames, gaps, p50/p99/p99.9 µs, fps) and
# the daemon's drop counters; JSON in out/latency/.
#
# Environment: FACERELAY_OUT (rigs, logs and JSON go to FACERELAY_OUT/latency, default
# out/latency; relative to the repository's root, or absolute), FACERELAY_BUILD (build
# folder, default build; configured and built with scripts/setup.sh when it is build).
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=30
encoding=float32
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --encoding) encoding="$2"; shift 2 ;;
    -h|--help) sed -n '2,16p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "latency.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
done

build=${FACERELAY_BUILD:-build}
source scripts/common.sh
build_tools facerelayd facerelay-rig facerelay-replay facerelay-sub
bin=$build/clients
out=$(absolute "${FACERELAY_OUT:-out}/latency")
mkdir -p "$out"

# The shipped rigs: with the example correction learnt from the kit's expression shapes.
rigs=(target_a target_b actor target_a_scaled)
for r in target_a target_b actor; do
  build_rig "$bin/facerelay-rig" "$out/$r.rig" "$kit/identities/$r.obj" "${ict_examples[@]}" \
    >/dev/null
done
build_rig "$bin/facerelay-rig" "$out/target_a_scaled.rig" "$kit/identities/target_a.obj" \
  --scale 1.15,0.9,1.05 "${ict_examples[@]}" >/dev/null

# The daemon reads rig files from its --rig-directory only.
start_daemon "$out/facerelayd.log" --rig-directory "$out"

register=()
for r in "${rigs[@]}"; do register+=(--register "$r=$out/$r.rig"); done
rig_args=()
for r in "${rigs[@]}"; do rig_args+=(--rig "$r"); done

# The subscribers first (they wait for the rigs), then the source at 120 Hz: the 30 Hz
# take resampled by the face kit, looped.
for s in 1 2; do
  "$bin/facerelay-sub" --connect "127.0.0.1:$tcp" "${rig_args[@]}" --wait 20 \
    --encoding "$encoding" --duration "$seconds" --quiet --name "latency-sub-$s" \
    --json "$out/subscriber_$s.json" >"$out/subscriber_$s.txt" 2>&1 &
  pids+=("$!")
  sub_pids+=("$!")
done
"$bin/facerelay-replay" --take data/takes/arkit/alex_rom_3.csv --rate 120 \
  --udp "127.0.0.1:$udp" --control "127.0.0.1:$tcp" "${register[@]}" --bind \
  --calibrate-frame 0 --loop --quiet >"$out/replay.txt" 2>&1 &
pids+=("$!")

for pid in "${sub_pids[@]}"; do wait "$pid" || true; done
for s in 1 2; do
  echo "== subscriber $s ($encoding, $seconds s)"
  cat "$out/subscriber_$s.txt"
done
echo "== the daemon's drop counters and stage latencies (http://127.0.0.1:$metrics/metrics)"
exec 3<>"/dev/tcp/127.0.0.1/$metrics"
printf 'GET /metrics HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n' >&3
cat <&3 >"$out/metrics.txt"
exec 3<&-
grep -E '^facerelay_(drops_total|subscriber_frames_dropped_total)' "$out/metrics.txt" || true
# Mean per stage: _sum / _count of each stage's histogram.
awk '/^facerelay_stage_latency_seconds_(sum|count)/ {
       match($0, /stage="[a-z]+"/); stage = substr($0, RSTART + 7, RLENGTH - 8)
       if ($0 ~ /_sum/) sum[stage] = $2; else count[stage] = $2 }
     END { for (s in sum) if (count[s] > 0)
             printf "stage %-7s mean %8.1f us over %d\n", s, 1e6 * sum[s] / count[s], count[s] }' \
  "$out/metrics.txt"
