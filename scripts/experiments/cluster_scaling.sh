#!/usr/bin/env bash
# Generation wall time against workers (1, 2) with each executor on this machine, and the per-job
# overhead of each engine (docs/CLUSTER.md). Starts and stops its own local Slurm and Ray.
#   scripts/experiments/cluster_scaling.sh   (env: OUT, NGE, POP, STEPS, GENS)
source "$(dirname "$0")/common.sh"
POP="${POP:-8}" STEPS="${STEPS:-2000}" GENS="${GENS:-3}"
dir="$OUT/cluster"; rm -rf "$dir"; mkdir -p "$dir"
args=(evolve --task fish --population "$POP" --generations "$GENS" --steps-per-generation "$STEPS" --final-fraction 0 --seed 3)
go() { # go NAME ARGS...
  local name="$1"; shift
  "$NGE" "${args[@]}" --out "$dir/$name" "$@" > "$dir/$name.log" 2>&1 || { echo "failed: $dir/$name.log" >&2; exit 1; }
}
go local-1 --workers 1
go local-2 --workers 2
slurm="$dir/slurm-daemons"
conf=$("$ROOT/scripts/cluster/slurm-local.sh" start "$slurm" | sed -n 's/^SLURM_CONF=//p')
trap '"$ROOT/scripts/cluster/slurm-local.sh" stop "$slurm"; "$ROOT/scripts/cluster/ray-local.sh" stop "$dir/ray-daemons" 2>/dev/null || true' EXIT
SLURM_CONF="$conf" go slurm-1 --executor slurm --max-jobs 1
SLURM_CONF="$conf" go slurm-2 --executor slurm --max-jobs 2
"$ROOT/scripts/cluster/slurm-local.sh" stop "$slurm"
addr=$("$ROOT/scripts/cluster/ray-local.sh" start "$dir/ray-daemons" | sed -n 's/^RAY_ADDRESS=//p')
go ray-2 --executor ray --ray-address "$addr"
"$ROOT/scripts/cluster/ray-local.sh" kill-worker "$dir/ray-daemons"
go ray-1 --executor ray --ray-address "$addr"
python3 - "$dir" <<'PY'
import json, os, statistics, sys
d = sys.argv[1]
print("| executor | workers | generation wall time (s), median | sum of job times per generation (s) | driver (s) | wall time per job beyond its own (s) |")
print("|---|---|---|---|---|---|")
for name in ["local-1", "local-2", "slurm-1", "slurm-2", "ray-1", "ray-2"]:
    gens = sorted(os.listdir(f"{d}/{name}/generations"), key=int)
    recs = [json.load(open(f"{d}/{name}/generations/{g}/generation.json")) for g in gens]
    wall = statistics.median(r["secs"] for r in recs)
    jobs = statistics.median(sum(s["secs"] for s in r["species"]) for r in recs)
    drv = statistics.median(r["driver_secs"] for r in recs)
    w = int(name.split("-")[1])
    n = len(recs[0]["species"])
    over = (wall - jobs / w) * w / n
    print(f"| {name.split('-')[0]} | {w} | {wall:.1f} | {jobs:.1f} | {drv:.2f} | {over:.2f} |")
PY
