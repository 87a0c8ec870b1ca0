#!/usr/bin/env bash
# The graph policy against nge's MLP (docs/BENCHMARKS.md, "Graph policy against the MLP"):
# the same robots, steps and seeds for each network; greedy and stochastic returns of each result.
# Needs the public robots scripts/setup.sh unpacks. (env: SEEDS, OUT, JOBS, NGE)
source "$(dirname "$0")/common.sh"
P="${NGE_HOME:-/opt/nge}/public-robots"
[ -f "$P/gymnasium/half_cheetah.xml" ] || { echo "run scripts/setup.sh first: $P is missing" >&2; exit 1; }
POL="$ROOT/scripts/experiments/policy.sh"
FAST=(--minibatch 512 --epochs 4)
for net in mlp hyper; do
  # An ordinary half-cheetah MJCF in its own world, with nge train's defaults (PPO 64 x 10).
  "$POL" "hc100k-$net" "$P/gymnasium/half_cheetah.xml" forward 100000 --net "$net"
  for steps in 100000 1000000; do
    tag=$([ "$steps" = 100000 ] && echo 100k || echo 1m)
    "$POL" "hcfast$tag-$net" "$P/gymnasium/half_cheetah.xml" forward "$steps" --net "$net" "${FAST[@]}"
    "$POL" "cheetah$tag-$net" "$ROOT/assets/cheetah.xml" cheetah "$steps" --net "$net" "${FAST[@]}"
    "$POL" "walker$tag-$net" "$ROOT/assets/walker.xml" walker "$steps" --net "$net" "${FAST[@]}"
    "$POL" "fish$tag-$net" "$ROOT/assets/fish.xml" fish "$steps" --net "$net" "${FAST[@]}"
  done
done
# The paper's NerveNet++ (the old default) at 100k steps, for the record.
"$POL" "hc100k-nervenet" "$P/gymnasium/half_cheetah.xml" forward 100000 --net nervenet
"$POL" "cheetah100k-nervenet" "$ROOT/assets/cheetah.xml" cheetah 100000 --net nervenet "${FAST[@]}"
"$POL" "walker100k-nervenet" "$ROOT/assets/walker.xml" walker 100000 --net nervenet "${FAST[@]}"
python3 "$ROOT/scripts/experiments/policy_table.py" "$OUT"/policy/*
