#!/usr/bin/env bash
# Figure 4: fine-tuning a hand design (topology free, topology kept) against training the fixed
# design alone with the same budget. Usage: scripts/experiments/fig4.sh [cheetah walker fish]
# (env: SEEDS, BUDGET, WORKERS, OUT)
source "$(dirname "$0")/common.sh"
for task in ${@:-cheetah}; do
  for seed in $SEEDS; do
    run "fig4-$task-finetune-s$seed" finetune "$ROOT/assets/$task.xml" --task "$task" --seed "$seed"
    run "fig4-$task-keeptopo-s$seed" finetune "$ROOT/assets/$task.xml" --task "$task" --keep-topology --seed "$seed"
    fixed "fig4-$task-fixed-s$seed" "$ROOT/assets/$task.xml" "$task" "$seed"
  done
done
python3 "$ROOT/scripts/experiments/table.py" "$OUT"/fig4-*
