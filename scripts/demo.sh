#!/usr/bin/env bash
# The main job: sets up, builds, and runs the face kit on a bundled take — synthesises the
# markers an optical system would have recorded on the actor for a Live Link Face take,
# writes them as C3D and prints the take's summary.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh facerelay-kit
out=${FACERELAY_OUT:-out}
mkdir -p "$out"
./build/clients/facerelay-kit synth \
  --kit data/ict-facekit \
  --layout data/ict-facekit/markers/ict39.json \
  --actor data/ict-facekit/identities/actor.obj \
  --take data/takes/arkit/alex_rom_3.csv \
  --head-motion synthetic --noise-mm 0.5 --dropout-rate 0.02 --seed 1 \
  --out "$out/alex_rom_3.c3d"
./build/clients/facerelay-kit summary "$out/alex_rom_3.c3d"
