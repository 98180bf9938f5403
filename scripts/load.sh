#!/usr/bin/env bash
# The load scenarios of issue 9, each against its floor measured in the same run: builds
# facerelayd, facerelay-rig and facerelay-load, builds the corrected ICT rigs (as
# latency.sh: target_a, target_b, actor, target_a scaled by 1.15, 0.9, 1.05; examples
# from the kit's expression shapes), starts a fresh facerelayd on ephemeral loopback
# ports per scenario and runs facerelay-load on it (clients/load/: floor and daemon runs
# interleaved, the daemon's CPU from /proc, its drops from GetStats and /metrics).
#
#   scripts/load.sh [--scenario NAME] [--seconds S] [--repeat K]
#
#   --scenario latency     4 rigs x 2 subscriber connections, 120 Hz, float32 [60 s]
#              fanout32    32 rigs (the four, 8 times each) to one connection, 120 Hz,
#                          delta-int16 [60 s]; reports the drops
#              throughput  fanout32's shape as fast as possible, MB/s against raw
#                          loopback TCP for the same bytes [30 s]
#              idle-demo   the demo's shape: target_a and target_b, 1 connection, 30 Hz,
#                          float32, head motion, 0.5 mm noise, 2% dropouts [30 s]
#              subscribers one corrected rig (target_a) to --subscribers connections,
#                          120 Hz, in --encoding [10 s]: how many one node sustains
#              nats        one corrected rig (target_a), 120 Hz, in --encoding, to
#                          --subscribers TCP connections AND as many NATS subscribers
#                          in the same runs (a nats-server started here on an ephemeral
#                          loopback port, facerelayd --nats); latency and drops of each
#                          [10 s]
#              all         the four above subscribers in turn [default: latency]
#   --seconds S            measured seconds per run instead of the scenario's
#   --repeat K             floor/daemon pairs per scenario [3]
#   --subscribers S        the subscribers and nats scenarios' connections [16]
#   --encoding E           their float32, int16 or drive [float32]
#
# Environment: FACERELAY_OUT (default out; everything goes to FACERELAY_OUT/load/,
# relative to the repository's root or absolute), FACERELAY_BUILD (build folder, default
# build; configured and built with scripts/setup.sh when it is build),
# FACERELAY_DAEMON_ARGS (more facerelayd flags, split at spaces, e.g. "--worker-threads 4").
# Prints the commit
# measured; Ctrl-C stops the tool (which prints what it measured), then the daemon.
set -euo pipefail
cd "$(dirname "$0")/.."

scenario=latency
seconds=""
repeat=3
subscribers=16
encoding=float32
while [ $# -gt 0 ]; do
  case "$1" in
    --scenario) scenario="$2"; shift 2 ;;
    --seconds) seconds="$2"; shift 2 ;;
    --repeat) repeat="$2"; shift 2 ;;
    --subscribers) subscribers="$2"; shift 2 ;;
    --encoding) encoding="$2"; shift 2 ;;
    -h|--help) sed -n '2,30p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "load.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
done
case "$scenario" in
  latency|fanout32|throughput|idle-demo|subscribers|nats) scenarios=("$scenario") ;;
  all) scenarios=(latency fanout32 throughput idle-demo) ;;
  *) echo "load.sh: unknown scenario '$scenario' (try --help)" >&2; exit 2 ;;
esac

build=${FACERELAY_BUILD:-build}
source scripts/common.sh
build_tools facerelayd facerelay-rig facerelay-load
bin=$build/clients
out=$(absolute "${FACERELAY_OUT:-out}/load")
mkdir -p "$out"

rigs=(target_a target_b actor target_a_scaled)
for r in target_a target_b actor; do
  build_rig "$bin/facerelay-rig" "$out/$r.rig" "$kit/identities/$r.obj" "${ict_examples[@]}" \
    >/dev/null
done
build_rig "$bin/facerelay-rig" "$out/target_a_scaled.rig" "$kit/identities/target_a.obj" \
  --scale 1.15,0.9,1.05 "${ict_examples[@]}" >/dev/null

commit=$(git rev-parse --short HEAD)
git diff --quiet HEAD -- core proto server clients || commit+=" (with uncommitted changes)"

# run_scenario NAME: a fresh daemon, facerelay-load with the scenario's preset, the
# daemon stopped again.
# start_nats_server DIR: Debian's nats-server on an ephemeral loopback port (-p -1: it
# writes the port to its ports file in DIR); its URL in nats_url.
start_nats_server() {
  local dir=$1 ports i
  command -v nats-server >/dev/null ||
    { echo "load.sh: no nats-server (scripts/setup.sh installs Debian's)" >&2; exit 1; }
  nats-server -a 127.0.0.1 -p -1 --ports_file_dir "$dir" -l "$dir/nats-server.log" &
  pids+=("$!")
  ports="$dir/nats-server_$!.ports"
  for i in $(seq 100); do [ -s "$ports" ] && break; sleep 0.1; done
  nats_url=$(grep -o 'nats://127.0.0.1:[0-9]*' "$ports") ||
    { echo "load.sh: nats-server did not start; see $dir/nats-server.log" >&2; exit 1; }
}

run_scenario() {
  local name=$1 duration args=()
  case "$name" in
    latency)
      duration=60
      for r in "${rigs[@]}"; do args+=(--register "$r=$out/$r.rig"); done
      args+=(--subscribers 2 --rate 120 --encoding float32) ;;
    fanout32|throughput)
      duration=60
      for copy in 1 2 3 4 5 6 7 8; do
        for r in "${rigs[@]}"; do args+=(--register "${r}_$copy=$out/$r.rig"); done
      done
      args+=(--subscribers 1 --encoding int16)
      if [ "$name" = throughput ]; then
        duration=30
        args+=(--as-fast-as-possible)
      else
        args+=(--rate 120)
      fi ;;
    nats)
      duration=10
      args+=(--register "target_a=$out/target_a.rig" --subscribers "$subscribers" --rate 120
        --encoding "$encoding" --nats-subscribers "$subscribers") ;;
    subscribers)
      duration=10
      args+=(--register "target_a=$out/target_a.rig" --subscribers "$subscribers" --rate 120
        --encoding "$encoding") ;;
    idle-demo)
      duration=30
      args+=(--register "target_a=$out/target_a.rig" --register "target_b=$out/target_b.rig"
        --subscribers 1 --rate 30 --encoding float32
        --head-motion synthetic --noise-mm 0.5 --dropout-rate 0.02) ;;
  esac
  [ -z "$seconds" ] || duration=$seconds
  local dir="$out/$name"
  mkdir -p "$dir"
  local daemon_args=(--rig-directory "$out")  # rig files are read from there only
  # shellcheck disable=SC2206  # words on purpose: several flags
  [ -z "${FACERELAY_DAEMON_ARGS:-}" ] || daemon_args+=(${FACERELAY_DAEMON_ARGS})
  if [ "$name" = nats ]; then
    start_nats_server "$dir"
    args+=(--nats "$nats_url")
    daemon_args+=(--nats "$nats_url" --nats-encodings "$encoding")
  fi
  start_daemon "$dir/facerelayd.log" "${daemon_args[@]}"
  echo "== load.sh $name: commit $commit, facerelayd pid $daemon_PID ($listening), $duration s" \
    "per run, $repeat floor/daemon pair(s)"
  "$bin/facerelay-load" --control "127.0.0.1:$tcp" --udp "127.0.0.1:$udp" \
    --metrics "127.0.0.1:$metrics" --daemon-pid "$daemon_PID" "${args[@]}" \
    --duration "$duration" --repeat "$repeat" --json "$dir/load.json" |
    tee -i "$dir/load.txt"
  stop_daemon
  echo "== load.sh $name: figures in $dir/load.txt and load.json, daemon log $dir/facerelayd.log"
}

for s in "${scenarios[@]}"; do run_scenario "$s"; done
