#!/usr/bin/env bash
# The defaults of nge evolve (docs/BENCHMARKS.md, "Search defaults"): population and PPO steps
# per species and generation at a fixed budget, against the reference preset.
# Usage: scripts/experiments/defaults.sh [fish walker]   (env: SEEDS, BUDGET, WORKERS, OUT)
source "$(dirname "$0")/common.sh"
for task in ${@:-fish walker}; do
  for seed in $SEEDS; do
    for pop in 8 16 32; do
      run "defaults-$task-pop$pop-s$seed" evolve --task "$task" --population "$pop" --seed "$seed"
    done
    run "defaults-$task-pop16-spg4000-s$seed" evolve --task "$task" --steps-per-generation 4000 --seed "$seed"
    run "defaults-$task-reference-s$seed" evolve --task "$task" --preset reference --seed "$seed"
  done
done
python3 "$ROOT/scripts/experiments/table.py" "$OUT"/defaults-*
