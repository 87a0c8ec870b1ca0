#!/usr/bin/env bash
# Figure 2 of the paper: NGE against ESS-Sims and RGS, growing fish and walkers from random graphs.
# Usage: scripts/experiments/fig2.sh [fish|walker ...]   (env: SEEDS, BUDGET, WORKERS, OUT)
source "$(dirname "$0")/common.sh"
for task in ${@:-fish walker}; do
  for seed in $SEEDS; do
    for method in nge ess-sims rgs; do
      run "fig2-$task-$method-s$seed" evolve --task "$task" --method "$method" --seed "$seed"
    done
  done
done
python3 "$ROOT/scripts/experiments/table.py" "$OUT"/fig2-*
