#!/usr/bin/env bash
# The studies' scaling on this machine (docs/cluster.md): the 900-run Monte Carlo and the paper's swarm
# (20 particles x 100 samples x 50 generations) on 1 rank x 1 thread, 1 rank x 2 threads and 2 ranks x
# 1 thread, each checked against the first run's bytes. Needs Open MPI; takes about half an hour.
# The ranks run unbound (--bind-to none); mc-2x1-bound is Open MPI's default binding (a core each),
# where a rank's main thread shares its compute thread's core.
# Usage: scripts/scaling.sh [OUT_DIR]   (default: runs/scaling)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/scaling}"
mkdir -p "$out"
cargo build --release --locked -p rths-studies --features mpi
rths=target/release/rths
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
run() { # name, command...
  local name=$1; shift
  local start ms
  start=$(date +%s%N)
  "$@" --out "$out/$name" > "$out/$name.log" 2>&1
  ms=$(( ($(date +%s%N) - start) / 1000000 ))
  printf '%-10s %6d.%03d s   %s\n' "$name" $((ms / 1000)) $((ms % 1000)) \
    "$(grep -E 'runs in|simulations in' "$out/$name.log" | tail -1)"
}
run mc-1x1 "$rths" montecarlo --jobs 1
run mc-1x2 "$rths" montecarlo --jobs 2
run mc-2x1 mpirun --oversubscribe --bind-to none -np 2 "$rths" montecarlo --jobs 1
run mc-2x1-bound mpirun --oversubscribe -np 2 "$rths" montecarlo --jobs 1
run tune-1x1 "$rths" tune --jobs 1
run tune-1x2 "$rths" tune --jobs 2
run tune-2x1 mpirun --oversubscribe --bind-to none -np 2 "$rths" tune --jobs 1
for d in mc-1x2 mc-2x1 mc-2x1-bound; do cmp "$out/mc-1x1/runs.csv" "$out/$d/runs.csv" && echo "$d: runs.csv the same"; done
for d in tune-1x2 tune-2x1; do cmp "$out/tune-1x1/checkpoint.json" "$out/$d/checkpoint.json" && echo "$d: the same swarm"; done
