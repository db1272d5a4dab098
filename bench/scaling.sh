#!/usr/bin/env bash
# Wall-clock scaling of the service from 1 to 2 workers on this machine, and
# the coordinator's merge figures: `coordinator serve` on loopback plus N
# `worker join` processes (1 render thread each), timed from the serve start
# to its exit (every frame final). Prints one line per run; docs/benchmarks.md
# records them.
#
#   bench/scaling.sh [SCENE] [INTEGRATOR] [RESOLUTION] [FRAMES] [ITERATIONS]
set -euo pipefail
cd "$(dirname "$0")/.."
SCENE=${1:-scenes/cornell-caustics/cornell-caustics.gltf}
INTEGRATOR=${2:-pmcer-time}
RES=${3:-64x64}
FRAMES=${4:-0..8}
ITER=${5:-2}
BIN=${SWEEP_BIN:-target/release}
COORD="$BIN/coordinator"
WORKER="$BIN/worker"
[ -x "$COORD" ] && [ -x "$WORKER" ] || { echo "build first: cargo build --release -p sweep-coordinator -p sweep-worker" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for n in 1 2; do
  out="$tmp/out$n"
  start=$(date +%s.%N)
  "$COORD" serve "$SCENE" --out "$out" --listen 127.0.0.1:0 --integrator "$INTEGRATOR" \
    --resolution "$RES" --frames "$FRAMES" --iterations "$ITER" --seed 1 --linger-ms 300 2>"$tmp/serve$n.log" &
  spid=$!
  while [ ! -s "$out/.sweep/addr" ]; do sleep 0.05; done
  ready=$(date +%s.%N)
  addr=$(cat "$out/.sweep/addr")
  pids=()
  for i in $(seq 1 "$n"); do
    "$WORKER" join --host "http://$addr" --threads 1 --name "w$i" --cache "$tmp/cache" 2>"$tmp/w$n-$i.log" &
    pids+=($!)
  done
  wait "$spid"
  end=$(date +%s.%N)
  for p in "${pids[@]}"; do wait "$p" || true; done
  st="$out/.sweep/status.json"
  python3 - "$st" "$n" "$start" "$ready" "$end" "$INTEGRATOR" "$RES" "$FRAMES" "$ITER" <<'PY'
import json, sys
st = json.load(open(sys.argv[1]))
n, start, ready, end = int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])
t = st.get("tasks", {})
print(f"{sys.argv[6]} {sys.argv[7]} frames {sys.argv[8]} x{sys.argv[9]} iterations, {n} worker(s) x 1 thread: "
      f"{end - start:.2f} s wall ({ready - start:.2f} s to listen), {end - ready:.2f} s after listening; "
      f"merge per result {st.get('merge_ms_mean', 0):.2f} ms mean / {st.get('merge_ms_max', 0):.2f} ms max, "
      f"iteration merge {st.get('iteration_merge_ms_mean', 0):.2f} ms, "
      f"{st.get('result_bytes_received', 0) / max(1, t.get('committed', 1)) / 1e6:.3f} MB on the wire per task")
PY
done
