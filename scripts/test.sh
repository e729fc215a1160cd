#!/usr/bin/env bash
# The project's test command: formatting, lints, then every unit and integration test.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# The daemon tests drive the binaries of all three daemons: build them first.
cargo build --workspace --bins --locked
cargo test --workspace --locked
# The studies over MPI (rths-studies feature `mpi`) need Open MPI and libclang to build; CI installs
# them (.ci/run). Elsewhere they run where Open MPI is, and are named as skipped where it is not.
if command -v mpirun >/dev/null 2>&1 && command -v mpicc >/dev/null 2>&1; then
  cargo clippy -p rths-studies --all-targets --features mpi --locked -- -D warnings
  cargo test -p rths-studies --features mpi --locked --test it cluster_mpi
elif [ "${CI:-}" = "true" ]; then
  echo "error: the MPI tests need Open MPI: apt-get install openmpi-bin libopenmpi-dev libclang-dev" >&2
  exit 1
else
  echo "note: the MPI tests were skipped: no Open MPI here (apt-get install openmpi-bin libopenmpi-dev libclang-dev)" >&2
fi
