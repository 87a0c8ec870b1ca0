#!/usr/bin/env python3
"""Summarizes experiment runs: mean ± std over seeds of the best fitness reached within the
budget, and fitness-vs-steps curves as CSV beside the runs. Standard library only.

Usage: table.py RUN_DIR...   (runs named <experiment>-s<seed>)"""
import csv, json, os, re, statistics, sys
from collections import defaultdict


def evolution_curve(run):
    """(steps_total, best fitness so far) after each generation of an evolution run."""
    gens, g = [], 0
    while os.path.isfile(os.path.join(run, "generations", str(g), "generation.json")):
        with open(os.path.join(run, "generations", str(g), "generation.json")) as f:
            gens.append(json.load(f))
        g += 1
    curve, best = [], float("-inf")
    for rec in gens:
        fit = [s["fitness"] for s in rec["species"] if s["fitness"] is not None]
        if fit:
            best = max(best, max(fit))
        curve.append((rec["steps_total"], best))
    return curve


def train_curve(run):
    """(steps, best mean return so far) after each PPO update of a fixed-design run."""
    curve, best = [], float("-inf")
    with open(os.path.join(run, "metrics.jsonl")) as f:
        for line in f:
            d = json.loads(line)
            if d.get("mean_return") is not None:
                best = max(best, d["mean_return"])
                curve.append((d["steps"], best))
    return curve


def main(runs):
    groups = defaultdict(list)
    for run in runs:
        if not os.path.isdir(run):
            continue
        name = os.path.basename(os.path.normpath(run))
        curve = evolution_curve(run) if os.path.isfile(os.path.join(run, "run.toml")) else train_curve(run)
        if not curve:
            continue
        with open(os.path.join(run, "curve.csv"), "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["env_steps", "fitness"])
            w.writerows(curve)
        groups[re.sub(r"-s\d+$", "", name)].append(curve)
    print("| experiment | seeds | env steps (mean) | best fitness, mean ± std |")
    print("|---|---|---|---|")
    for name, curves in sorted(groups.items()):
        finals = [c[-1][1] for c in curves]
        steps = statistics.mean(c[-1][0] for c in curves)
        std = statistics.stdev(finals) if len(finals) > 1 else 0.0
        print(f"| {name} | {len(curves)} | {steps:,.0f} | {statistics.mean(finals):.2f} ± {std:.2f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
