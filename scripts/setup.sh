#!/usr/bin/env bash
# Installs facerelay's Debian packages when any is missing (idempotent; runs as root,
# uses sudo only when not root), then configures and builds the project in build/.
#   scripts/setup.sh [cmake target...]
#   scripts/setup.sh --packages-only [extra Debian package...]   (installs, builds nothing;
#                                      fuzz.sh and sanitize.sh add clang this way)
set -euo pipefail
cd "$(dirname "$0")/.."
packages_only=0
extra_packages=()
if [ "${1:-}" = "--packages-only" ]; then
  packages_only=1
  shift
  extra_packages=("$@")
  set --
fi

packages=(
  build-essential cmake ninja-build pkg-config git python3-yaml
  libeigen3-dev libboost-all-dev libprotobuf-dev protobuf-compiler libspdlog-dev
  libgtest-dev libgmock-dev libbenchmark-dev libtinyobjloader-dev nlohmann-json3-dev libpng-dev
  libassimp-dev nettle-dev
  chromium
  nats-server libnats-dev
)
# The browser viewer (clients/viewer/) is built with node and npm: Debian's when the machine
# has none of its own.
command -v npm >/dev/null 2>&1 || packages+=(nodejs npm)
packages+=("${extra_packages[@]}")
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

[ "$packages_only" -eq 0 ] || exit 0

# The viewer: its npm packages (npm ci, from the committed lockfile) when missing or older
# than the lockfile, and its build into clients/viewer/dist when older than its sources.
viewer=clients/viewer
if [ ! -f "$viewer/node_modules/.package-lock.json" ] ||
   [ "$viewer/node_modules/.package-lock.json" -ot "$viewer/package-lock.json" ]; then
  echo "setup: npm ci in $viewer"
  (cd "$viewer" && npm ci --no-audit --no-fund --loglevel=error)
fi
# Two pages: the live view (index.html) and the marker editor (editor.html).
if [ ! -f "$viewer/dist/index.html" ] || [ ! -f "$viewer/dist/editor.html" ] ||
   [ -n "$(find "$viewer/src" "$viewer/index.html" "$viewer/editor.html" \
     "$viewer/vite.config.js" "$viewer/package-lock.json" proto/facerelay.proto \
     -newer "$viewer/dist/index.html" \
     -not -path "$viewer/src/gen/*" -print -quit)" ]; then
  echo "setup: building the viewer into $viewer/dist"
  (cd "$viewer" && npm run build --silent >/dev/null)
fi

# The glTF validator that ctest's gltf_validator_test runs (tests/gltf/): npm ci from its
# committed lockfile, like the viewer's.
gltf_tests=tests/gltf
if [ ! -f "$gltf_tests/node_modules/.package-lock.json" ] ||
   [ "$gltf_tests/node_modules/.package-lock.json" -ot "$gltf_tests/package-lock.json" ]; then
  echo "setup: npm ci in $gltf_tests"
  (cd "$gltf_tests" && npm ci --no-audit --no-fund --loglevel=error)
fi

jobs=$(nproc 2>/dev/null || echo 2)
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
if [ $# -gt 0 ]; then
  cmake --build build -j "$jobs" --target "$@"
else
  cmake --build build -j "$jobs"
fi
