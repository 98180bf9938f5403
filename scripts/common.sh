# Shared by demo.sh, latency.sh, load.sh, eval.sh, live_link_face.sh, viewer_bench.sh and
# the browser tests
# (sourced, from the repository's root): the bundled ICT data, the rigs they build, the
# tools they build, and the daemon they start on loopback.
# A script that builds elsewhere than build/ sets `build` (FACERELAY_BUILD) first.

kit=data/ict-facekit
layout=$kit/markers/ict39.json
# The target's example poses for the example correction (core/example_correction.h): the
# kit's expression shapes, whose deltas from the generic neutral apply to any identity.
ict_examples=(--examples "$kit/expressions" --examples-neutral "$kit/generic_neutral_mesh.obj")
# The drawable mesh's UVs and material parts (get_rig_mesh, the viewer): the kit's
# identities have none, its generic neutral (the same faces) has them.
ict_drawable=(--drawable-from "$kit/generic_neutral_mesh.obj")

# build_tools TARGET...: builds the targets in ${build:-build} (FACERELAY_BUILD): through
# setup.sh for build/ (which installs what is missing), with cmake --build elsewhere.
build_tools() {
  if [ "${build:-build}" = build ]; then
    bash scripts/setup.sh "$@"
  else
    cmake --build "$build" --target "$@" -j 2
  fi
}

# require_browser_page NAME PAGE: exits 1, naming the script NAME, unless the viewer's build
# holds PAGE (index.html, editor.html) and Debian's Chromium (or FACERELAY_CHROMIUM) is there.
require_browser_page() {
  [ -f "clients/viewer/dist/$2" ] ||
    { echo "$1: clients/viewer/dist is not built (scripts/setup.sh runs npm ci and npm run build)" >&2; exit 1; }
  [ -x "${FACERELAY_CHROMIUM:-/usr/bin/chromium}" ] ||
    { echo "$1: no Chromium at ${FACERELAY_CHROMIUM:-/usr/bin/chromium} (scripts/setup.sh installs Debian's chromium)" >&2; exit 1; }
}

# absolute PATH: PATH made absolute against the current folder (the repository's root),
# an absolute PATH as it is. Rigs are registered by absolute path (the daemon resolves a
# relative one against its state directory), and FACERELAY_OUT may be either:
# "$PWD/$out" named /repo//abs/out for an absolute out, a rig that never came.
absolute() {
  case "$1" in
    /*) printf '%s\n' "$1" ;;
    *) printf '%s\n' "$PWD/$1" ;;
  esac
}

# build_rig TOOL RIG MESH [build options...]: builds RIG on MESH (one of the kit's
# identities) with the ict39 layout and the kit's drawable attributes (printing the build
# summary) when it is missing or older than the tool, the mesh or the layout.
build_rig() {
  local tool=$1 rig=$2 mesh=$3
  shift 3
  if [ ! -s "$rig" ] || [ "$rig" -ot "$tool" ] || [ "$rig" -ot "$mesh" ] ||
     [ "$rig" -ot "$layout" ]; then
    "$tool" build --mesh "$mesh" --layout "$layout" --out "$rig" "${ict_drawable[@]}" "$@"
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

# start_daemon LOG [facerelayd options...]: starts ${build:-build}/server/facerelayd on
# ephemeral loopback ports (stderr to LOG, its pid in daemon_PID) and reads the ports from
# its first stdout line into udp, tcp, metrics (and the whole line into listening).
start_daemon() {
  local log=$1
  shift
  coproc daemon { exec "${build:-build}/server/facerelayd" --udp-port 0 --tcp-port 0 \
    --metrics-port 0 "$@" 2>"$log"; }
  pids+=("$daemon_PID")
  read -r -t 10 listening <&"${daemon[0]}" ||
    { echo "$(basename "$0"): facerelayd did not start; see $log" >&2; exit 1; }
  udp=${listening#*udp=}; udp=${udp%% *}
  tcp=${listening#*tcp=}; tcp=${tcp%% *}
  metrics=${listening#*metrics=}; metrics=${metrics%% *}
}

# stop_daemon: stops the daemon start_daemon started (TERM, then waited for), so that a
# script can start another.
stop_daemon() {
  local pid=$daemon_PID kept=() p
  kill -TERM "$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
  for p in "${pids[@]}"; do [ "$p" = "$pid" ] || kept+=("$p"); done
  pids=("${kept[@]}")
}
