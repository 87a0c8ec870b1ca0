#!/usr/bin/env bash
# Shared settings of the experiments: a budget that fits 2 cores. Every run writes its own run
# directory under $OUT (default runs/experiments); run them again with --resume to continue.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
NGE="${NGE:-$ROOT/target/release/nge}"
[ -x "$NGE" ] || NGE="${CARGO_TARGET_DIR:-${NGE_HOME:-/opt/nge}/target}/release/nge"
OUT="${OUT:-runs/experiments}"
SEEDS="${SEEDS:-0 1 2}"
BUDGET="${BUDGET:-300000}"          # environment steps per run
WORKERS="${WORKERS:-2}"
mkdir -p "$OUT"
# Short episodes (250 actions) so that a small budget still spans many generations.
printf 'episode_steps = 250\n' > "$OUT/short.toml"
# Population 8, 4 environments per species, one PPO update of 2000 steps per species and
# generation (minibatch 512, 4 epochs: the fast settings of docs/BENCHMARKS.md).
COMMON=(--population 8 --envs 4 --steps-per-generation 2000 --budget-steps "$BUDGET" --workers "$WORKERS"
        --minibatch 512 --epochs 4 --task-config "$OUT/short.toml")
run() { # run NAME ARGS...: starts or resumes one run
  local name="$1"; shift
  if [ -f "$OUT/$name/run.toml" ]; then "$NGE" "$@" --out "$OUT/$name" --resume --budget-steps "$BUDGET" --workers "$WORKERS"
  else "$NGE" "$@" "${COMMON[@]}" --out "$OUT/$name"; fi
}
