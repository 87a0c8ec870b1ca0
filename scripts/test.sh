#!/usr/bin/env bash
# Runs every check CI runs: set-up (links only, fast when installed), the tests, rustfmt and clippy.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --deps
cargo test --locked
cargo fmt --check
cargo clippy --locked --all-targets -- -D warnings
