#!/usr/bin/env bash
# Figure 4: fine-tuning the bundled cheetah (topology free, topology kept) against training the
# fixed design with the same budget. (env: SEEDS, BUDGET, WORKERS, OUT)
source "$(dirname "$0")/common.sh"
for seed in $SEEDS; do
  run "fig4-cheetah-finetune-s$seed" finetune "$ROOT/assets/cheetah.xml" --task cheetah --seed "$seed"
  run "fig4-cheetah-keeptopo-s$seed" finetune "$ROOT/assets/cheetah.xml" --task cheetah --keep-topology --seed "$seed"
  # The fixed design: the same loop with only the start robot and no mutation that changes it
  # would still perturb it; a plain PPO run with the per-species budget is the fixed baseline.
  [ -f "$OUT/fig4-cheetah-fixed-s$seed/stats.json" ] || "$NGE" train "$ROOT/assets/cheetah.xml" --task cheetah \
    --task-config "$OUT/short.toml" --steps "$BUDGET" --envs 4 --minibatch 512 --epochs 4 --seed "$seed" \
    --out "$OUT/fig4-cheetah-fixed-s$seed"
done
python3 "$ROOT/scripts/experiments/table.py" "$OUT"/fig4-*
