#!/usr/bin/env bash
# NGE grown from scratch against the task's hand design (assets/<task>.xml) trained alone with
# the same budget of environment steps (the figure-4 style comparison of docs/RESULTS.md).
# Usage: scripts/experiments/hand.sh [fish walker cheetah]   (env: SEEDS, BUDGET, WORKERS, OUT)
source "$(dirname "$0")/common.sh"
for task in ${@:-fish walker cheetah}; do
  for seed in $SEEDS; do
    run "hand-$task-nge-s$seed" evolve --task "$task" --seed "$seed"
    fixed "hand-$task-alone-s$seed" "$ROOT/assets/$task.xml" "$task" "$seed"
  done
done
python3 "$ROOT/scripts/experiments/table.py" "$OUT"/hand-*
