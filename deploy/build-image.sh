#!/usr/bin/env bash
# Build the sweep image without pulling anything from a registry:
#   1. a Debian root file system made by debootstrap from Debian's packages,
#      imported as the base image `sweep-base:bookworm` (once);
#   2. the release binaries built on this machine;
#   3. deploy/Dockerfile.runtime on that base -> `sweep:local`.
# With a registry, `docker build -f deploy/Dockerfile -t sweep:local .` does it all.
set -euo pipefail
cd "$(dirname "$0")/.."
BASE=${SWEEP_BASE:-sweep-base:bookworm}
if ! docker image inspect "$BASE" >/dev/null 2>&1; then
  command -v debootstrap >/dev/null || { apt-get update -qq && apt-get install -y -qq debootstrap; }
  root=$(mktemp -d)
  debootstrap --variant=minbase bookworm "$root" "${DEBIAN_MIRROR:-http://deb.debian.org/debian}"
  # Trim what a container never needs.
  rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/usr/share/doc/* "$root"/usr/share/man/*
  tar -C "$root" -c . | docker import - "$BASE"
  rm -rf "$root"
fi
# SWEEP_BIN_DIR: use binaries built elsewhere (e.g. target/debug) instead of a release build.
BIN_DIR=${SWEEP_BIN_DIR:-}
if [ -z "$BIN_DIR" ]; then
  cargo build --release -p sweep-coordinator -p sweep-worker --bins
  BIN_DIR=target/release
fi
# A build context of its own (binaries + scenes), so that concurrent builds never mix.
ctx=$(mktemp -d)
trap 'rm -rf "$ctx"' EXIT
mkdir -p "$ctx/deploy/bin"
# Debug information is most of a binary's size (a test build's is ~110 MB) and
# a container never reads it: strip it where binutils are here. The same
# binary named twice (the test suite's `worker` is the coordinator's, which
# dispatches on its name) goes in once, with `worker` a link to it. On a
# machine with little disk this keeps the context and the layer to a
# fraction of two full copies.
put() {
  if command -v strip >/dev/null 2>&1; then
    strip --strip-debug -o "$2" "$1"
  else
    cp "$1" "$2"
  fi
}
put "$BIN_DIR/coordinator" "$ctx/deploy/bin/coordinator"
if cmp -s "$BIN_DIR/coordinator" "$BIN_DIR/worker"; then
  ln -s coordinator "$ctx/deploy/bin/worker"
else
  put "$BIN_DIR/worker" "$ctx/deploy/bin/worker"
fi
cp -r scenes "$ctx/scenes"
docker build -q -f deploy/Dockerfile.runtime --build-arg BASE="$BASE" -t "${SWEEP_IMAGE:-sweep:local}" "$ctx"
