#!/usr/bin/env bash
# Figure 4: fine-tuning a hand design (topology kept, the default; topology free) against training
# the fixed design alone with the same budget. Usage: scripts/experiments/fig4.sh [cheetah walker fish]
# (env: SEEDS, BUDGET, WORKERS, OUT; FREE_TOPOLOGY=0 skips the topology-free runs). The fixed
# design's runs are hand.sh's (the same settings), shared when both scripts run.
source "$(dirname "$0")/common.sh"
for task in ${@:-cheetah}; do
  for seed in $SEEDS; do
    run "fig4-$task-finetune-s$seed" finetune "$ROOT/assets/$task.xml" --task "$task" --seed "$seed"
    [ "${FREE_TOPOLOGY:-1}" = 0 ] ||
      run "fig4-$task-free-s$seed" finetune "$ROOT/assets/$task.xml" --task "$task" --keep-topology false --seed "$seed"
    fixed "hand-$task-alone-s$seed" "$ROOT/assets/$task.xml" "$task" "$seed"
  done
done
python3 "$ROOT/scripts/experiments/table.py" "$OUT"/fig4-* "$OUT"/hand-*-alone-*
