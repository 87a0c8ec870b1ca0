#!/usr/bin/env bash
# The policy comparison of docs/BENCHMARKS.md: PPO on a fixed robot with one network against
# another, several seeds, then the greedy (mean action) and stochastic returns of each result.
#
#   scripts/experiments/policy.sh NAME ROBOT TASK STEPS [nge train flags...]
#
# writes $OUT/policy/NAME-s<seed>/ (a `nge train` folder plus eval.json) for each seed in $SEEDS,
# $JOBS runs at a time (default 2), then prints the summary table of every run of NAME.
# Example: scripts/experiments/policy.sh cheetah-mlp assets/cheetah.xml cheetah 100000 --net mlp
set -euo pipefail
source "$(dirname "$0")/common.sh"
name="$1" robot="$2" task="$3" steps="$4"; shift 4
JOBS="${JOBS:-2}"
one() { # one SEED FLAGS...: train (or resume) and evaluate
  local seed="$1"; shift
  local dir="$OUT/policy/$name-s$seed"
  local resume=(); [ -f "$dir/stats.json" ] && resume=(--resume)
  "$NGE" train "$robot" --task "$task" --steps "$steps" --seed "$seed" --out "$dir" "${resume[@]}" "$@" \
    > "$dir.log" 2>&1 || { echo "train failed: $dir.log" >&2; return 1; }
  local greedy stoch
  greedy=$("$NGE" rollout "$robot" --task "$task" "${TASK_ARGS[@]}" --policy "$dir" --episodes 4 --seed 100 --json)
  stoch=$("$NGE" rollout "$robot" --task "$task" "${TASK_ARGS[@]}" --policy "$dir" --episodes 4 --seed 100 --json --stochastic)
  printf '{"greedy": %s, "stochastic": %s}\n' "$greedy" "$stoch" > "$dir/eval.json"
}
# Task flags the rollouts must repeat (--axis, --task-config) are picked out of the train flags.
TASK_ARGS=()
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
  case "${args[$i]}" in --axis|--task-config) TASK_ARGS+=("${args[$i]}" "${args[$((i + 1))]}");; esac
done
mkdir -p "$OUT/policy"
pids=()
for seed in $SEEDS; do
  one "$seed" "$@" &
  pids+=($!)
  if [ "${#pids[@]}" -ge "$JOBS" ]; then wait "${pids[0]}"; pids=("${pids[@]:1}"); fi
done
for p in "${pids[@]}"; do wait "$p"; done
python3 "$ROOT/scripts/experiments/policy_table.py" "$OUT"/policy/"$name"-s*
