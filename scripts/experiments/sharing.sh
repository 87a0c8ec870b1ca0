#!/usr/bin/env bash
# Policy sharing: does a child that inherits its parent's trained policy start ahead of a fresh
# one? Children of a trained parent (plausible random mutations), each trained for STEPS with the
# parent's policy and with a fresh one (250-step episodes, PPO 512 x 4); the table gives the
# training return of the first update (the starting policy's own episodes) and of the last.
#
#   scripts/experiments/sharing.sh ROBOT TASK PARENT_POLICY_DIR [CHILDREN] [STEPS]
# (env: OUT, NGE)
source "$(dirname "$0")/common.sh"
robot="$1" task="$2" parent="$3" children="${4:-6}" steps="${5:-20000}"
dir="$OUT/sharing/$(basename "$robot" .xml)-$task"; mkdir -p "$dir"
printf 'episode_steps = 250\n' > "$dir/short.toml"
common=(--task "$task" --task-config "$dir/short.toml" --steps "$steps" --minibatch 512 --epochs 4 --seed 0)
for k in $(seq 1 "$children"); do
  child="$dir/child$k.xml"
  [ -f "$child" ] || "$NGE" mutate "$robot" --task "$task" --op random --seed "$k" -o "$child" > /dev/null
  [ -f "$dir/inherit$k/stats.json" ] || "$NGE" train "$child" "${common[@]}" --init "$parent" --out "$dir/inherit$k" > /dev/null 2>&1
  [ -f "$dir/fresh$k/stats.json" ] || "$NGE" train "$child" "${common[@]}" --out "$dir/fresh$k" > /dev/null 2>&1
done
python3 - "$dir" "$children" <<'PY'
import json, statistics, sys
d, n = sys.argv[1], int(sys.argv[2])
def rets(run):
    rows = [json.loads(l) for l in open(f"{d}/{run}/metrics.jsonl")]
    r = [x["mean_return"] for x in rows if x.get("mean_return") is not None]
    return r[0], r[-1]
rows = [(k, rets(f"inherit{k}"), rets(f"fresh{k}")) for k in range(1, n + 1)]
print("| child | inherited: first update | inherited: last | fresh: first update | fresh: last |")
print("|---|---|---|---|---|")
for k, (i0, i1), (f0, f1) in rows:
    print(f"| {k} | {i0:.1f} | {i1:.1f} | {f0:.1f} | {f1:.1f} |")
m = lambda xs: f"{statistics.mean(xs):.1f} ± {statistics.stdev(xs):.1f}"
print(f"| mean | {m([r[1][0] for r in rows])} | {m([r[1][1] for r in rows])} | {m([r[2][0] for r in rows])} | {m([r[2][1] for r in rows])} |")
PY
