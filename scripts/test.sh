#!/usr/bin/env bash
# The project's test command: formatting, lints, then every unit and integration test.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# The daemon tests drive the binaries of all three daemons: build them first.
cargo build --workspace --bins --locked
cargo test --workspace --locked
