#!/usr/bin/env bash
# Shared settings of the experiments: a budget that fits 2 cores. Every run writes its own run
# directory under $OUT (default runs/experiments); run them again to continue (--resume).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
NGE="${NGE:-$ROOT/target/release/nge}"
[ -x "$NGE" ] || NGE="${CARGO_TARGET_DIR:-${NGE_HOME:-/opt/nge}/target}/release/nge"
OUT="${OUT:-runs/experiments}"
SEEDS="${SEEDS:-0 1 2}"
BUDGET="${BUDGET:-1000000}"         # environment steps per run
WORKERS="${WORKERS:-2}"
mkdir -p "$OUT"
# Searches use nge's default preset (fast: 16 species of 4 environments, 250-step episodes, one
# PPO update of 2000 steps per species and generation, minibatch 512, 4 epochs); a fixed design
# is trained with the same per-species settings for the whole budget.
# TASK_EXTRA adds task settings to every run, searches and fixed designs alike (e.g.
# TASK_EXTRA='alive_bonus = 1.0').
printf 'episode_steps = 250\n%b\n' "${TASK_EXTRA:-}" > "$OUT/short.toml"
FIXED=(--envs 4 --minibatch 512 --epochs 4 --task-config "$OUT/short.toml")
SEARCH_TASK=(); [ -n "${TASK_EXTRA:-}" ] && SEARCH_TASK=(--task-config "$OUT/short.toml")
run() { # run NAME ARGS...: starts or resumes one search
  local name="$1"; shift
  if [ -f "$OUT/$name/run.toml" ]; then "$NGE" "$@" --out "$OUT/$name" --resume --budget-steps "$BUDGET" --workers "$WORKERS"
  else "$NGE" "$@" "${SEARCH_TASK[@]}" --budget-steps "$BUDGET" --workers "$WORKERS" --out "$OUT/$name"; fi
}
fixed() { # fixed NAME ROBOT TASK SEED: the hand design trained alone with the budget, then evaluated
  local dir="$OUT/$1"
  local resume=(); [ -f "$dir/stats.json" ] && resume=(--resume)
  "$NGE" train "$2" --task "$3" "${FIXED[@]}" --steps "$BUDGET" --seed "$4" --out "$dir" "${resume[@]}"
  evaluate "$dir" "$2" "$3"
}
evaluate() { # evaluate POLICY_DIR ROBOT TASK: eval.json with mean-action and sampled returns
  local greedy stoch
  greedy=$("$NGE" rollout "$2" --task "$3" --task-config "$OUT/short.toml" --policy "$1" --episodes 4 --seed 100 --json)
  stoch=$("$NGE" rollout "$2" --task "$3" --task-config "$OUT/short.toml" --policy "$1" --episodes 4 --seed 100 --json --stochastic)
  printf '{"greedy": %s, "stochastic": %s}\n' "$greedy" "$stoch" > "$1/eval.json"
}
score() { # score RUN TASK: the final design of a search scored like a fixed design (evaluate), in RUN/final/eval.json
  grep -q '"eval": {' "$1/final/final.json" 2>/dev/null || { echo "score: $1 has not finished its final training" >&2; return 1; }
  evaluate "$1/final" "$1/final/species.xml" "$2"
}
