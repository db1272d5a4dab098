#!/usr/bin/env bash
# The compose cluster end to end: a coordinator and two workers render a
# short demo into a folder, and the frames must equal the embedded render
# (`coordinator render`, same flags) byte for byte.
#   deploy/compose-test.sh            (SWEEP_BIN_DIR=target/debug to skip the release build)
set -euo pipefail
cd "$(dirname "$0")/.."
project=${SWEEP_COMPOSE_PROJECT:-sweeptest$$}
# A tag of its own, so that concurrent runs never use each other's image.
export SWEEP_IMAGE=sweep:$project
deploy/build-image.sh
compose=(docker-compose)
command -v docker-compose >/dev/null || compose=(docker compose)
work=$(mktemp -d)
trap '"${compose[@]}" -p "$project" down -v >/dev/null 2>&1 || true; docker rmi "$SWEEP_IMAGE" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
export OUT="$work/cluster" FRAMES=0..3 RESOLUTION=32x32 INTEGRATOR=pt ITERATIONS=2 SEED=5
# A random token: the coordinator listens on 0.0.0.0 and refuses weak ones.
SWEEP_TOKEN=compose-$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')
export SWEEP_TOKEN
mkdir -p "$OUT"
"${compose[@]}" -p "$project" up --scale worker=2 --exit-code-from coordinator
BIN=${SWEEP_BIN_DIR:-target/release}
"$BIN/coordinator" render scenes/cornell-caustics/cornell-caustics.gltf --out "$work/embedded" \
  --frames "$FRAMES" --resolution "$RESOLUTION" --integrator "$INTEGRATOR" --iterations "$ITERATIONS" --seed "$SEED" 2>/dev/null
for f in "$work"/embedded/frame_*.exr; do
  cmp "$f" "$OUT/$(basename "$f")"
done
echo "compose cluster: $(ls "$work"/embedded/frame_*.exr | wc -l) frames identical to the embedded render"
