#!/usr/bin/env bash
# Figure 5a: GM-UC (Thompson sampling with a dropout mask) against greedy pruning by the surrogate
# and against no pruning, NGE on fish. (env: SEEDS, BUDGET, WORKERS, OUT)
source "$(dirname "$0")/common.sh"
for seed in $SEEDS; do
  for pruning in gm-uc greedy none; do
    run "fig5a-fish-$pruning-s$seed" evolve --task fish --method nge --pruning "$pruning" --seed "$seed"
  done
done
python3 "$ROOT/scripts/experiments/table.py" "$OUT"/fig5a-*
