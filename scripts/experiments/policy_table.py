#!/usr/bin/env python3
"""Summarizes `nge train` runs made by policy.sh: per group of seeds, the best mean training
return of an update, the mean training return over the last 10% of steps, and the greedy and
stochastic evaluation returns (eval.json). Standard library only.

Usage: policy_table.py RUN_DIR...   (runs named <name>-s<seed>)"""
import json, os, re, statistics, sys
from collections import defaultdict


def summary(run):
    rows = []
    with open(os.path.join(run, "metrics.jsonl")) as f:
        rows = [json.loads(l) for l in f if l.strip()]
    rets = [(r["steps"], r["mean_return"]) for r in rows if r.get("mean_return") is not None]
    if not rets:
        return None
    last_steps = rets[-1][0]
    tail = [v for s, v in rets if s >= 0.9 * last_steps] or [rets[-1][1]]
    out = {"steps": last_steps, "best": max(v for _, v in rets), "last": statistics.mean(tail)}
    out["secs"] = sum((b["steps"] - a["steps"]) / b["steps_per_s"] for a, b in zip([{"steps": 0}] + rows, rows))
    ev = os.path.join(run, "eval.json")
    if os.path.isfile(ev):
        with open(ev) as f:
            e = json.load(f)
        out["greedy"] = statistics.mean(e["greedy"]["returns"])
        out["stochastic"] = statistics.mean(e["stochastic"]["returns"])
    return out


def fmt(vals):
    vals = [v for v in vals if v is not None]
    if not vals:
        return "–"
    if len(vals) == 1:
        return f"{vals[0]:.1f}"
    return f"{statistics.mean(vals):.1f} ± {statistics.stdev(vals):.1f}"


def main(runs):
    groups = defaultdict(list)
    for run in runs:
        if os.path.isfile(os.path.join(run, "metrics.jsonl")):
            s = summary(run)
            if s:
                groups[re.sub(r"-s\d+$", "", os.path.basename(os.path.normpath(run)))].append(s)
    print("| run | seeds | steps | best train return | last 10% train return | greedy | stochastic | minutes |")
    print("|---|---|---|---|---|---|---|---|")
    for name, ss in sorted(groups.items()):
        per_seed = " / ".join(f"{s.get('greedy', float('nan')):.0f}" for s in ss)
        print(f"| {name} | {len(ss)} | {ss[0]['steps']:,} | {fmt([s['best'] for s in ss])} | "
              f"{fmt([s['last'] for s in ss])} | {fmt([s.get('greedy') for s in ss])} ({per_seed}) | "
              f"{fmt([s.get('stochastic') for s in ss])} | {statistics.mean(s['secs'] for s in ss) / 60:.1f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
