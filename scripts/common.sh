# Shared by demo.sh, latency.sh and eval.sh (sourced, from the repository's root): the
# bundled ICT data, the rigs they build, and the daemon they start on loopback.

kit=data/ict-facekit
layout=$kit/markers/ict39.json
# The target's example poses for the example correction (core/example_correction.h): the
# kit's expression shapes, whose deltas from the generic neutral apply to any identity.
ict_examples=(--examples "$kit/expressions" --examples-neutral "$kit/generic_neutral_mesh.obj")

# build_rig TOOL RIG MESH [build options...]: builds RIG on MESH with the ict39 layout
# (printing the build summary) when it is missing or older than the tool, the mesh or the
# layout.
build_rig() {
  local tool=$1 rig=$2 mesh=$3
  shift 3
  if [ ! -s "$rig" ] || [ "$rig" -ot "$tool" ] || [ "$rig" -ot "$mesh" ] ||
     [ "$rig" -ot "$layout" ]; then
    "$tool" build --mesh "$mesh" --layout "$layout" --out "$rig" "$@"
  fi
}

# Children started with `pids+=(...)` are stopped (TERM, then waited for) when the script
# exits, also on Ctrl-C.
pids=()
cleanup() {
  trap - EXIT INT TERM
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# start_daemon LOG [facerelayd options...]: starts facerelayd on ephemeral loopback ports
# (stderr to LOG) and reads the ports from its first stdout line into udp, tcp, metrics
# (and the whole line into listening).
start_daemon() {
  local log=$1
  shift
  coproc daemon { exec build/server/facerelayd --udp-port 0 --tcp-port 0 --metrics-port 0 \
    "$@" 2>"$log"; }
  pids+=("$daemon_PID")
  read -r -t 10 listening <&"${daemon[0]}" ||
    { echo "$(basename "$0"): facerelayd did not start; see $log" >&2; exit 1; }
  udp=${listening#*udp=}; udp=${udp%% *}
  tcp=${listening#*tcp=}; tcp=${tcp%% *}
  metrics=${listening#*metrics=}; metrics=${metrics%% *}
}
