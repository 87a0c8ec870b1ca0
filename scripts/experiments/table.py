#!/usr/bin/env python3
"""Summarizes experiment runs: mean ± std over seeds of the best fitness reached within the
budget, and fitness-vs-steps curves as CSV beside the runs. Standard library only.

Usage: table.py RUN_DIR...   (runs named <experiment>-s<seed>)"""
import csv, json, os, re, statistics, sys
from collections import defaultdict


def final_record(run):
    """final/final.json of a run whose best design had its final training, else None."""
    p = os.path.join(run, "final", "final.json")
    if not os.path.isfile(p):
        return None
    with open(p) as f:
        return json.load(f)


def evolution_curve(run):
    """(steps_total, best fitness so far) after each generation of an evolution run, and after
    its final training (the final design's last training return)."""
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
    fin = final_record(run)
    if curve and fin and fin.get("fitness") is not None:
        curve.append((curve[-1][0] + fin["steps"], max(best, fin["fitness"])))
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


def evolution_eval(run):
    """The mean-action return of the final design after its final training (final/eval.json,
    written by common.sh's `score` with the fixed designs' protocol, else final.json's own
    evaluation), else of the last generation's best species, if recorded."""
    scored = fixed_eval(os.path.join(run, "final"))
    if scored is not None:
        return scored
    fin = final_record(run)
    if fin and fin.get("eval"):
        return fin["eval"]["mean_return"]
    g, last = 0, None
    while os.path.isfile(os.path.join(run, "generations", str(g), "generation.json")):
        with open(os.path.join(run, "generations", str(g), "generation.json")) as f:
            e = json.load(f).get("best_eval")
        if e is not None:
            last = e["mean_return"]
        g += 1
    return last


def fixed_eval(run):
    """The trained policy's mean-action return (eval.json), if evaluated."""
    p = os.path.join(run, "eval.json")
    if not os.path.isfile(p):
        return None
    with open(p) as f:
        r = json.load(f)["greedy"]["returns"]
    return statistics.mean(r) if r else None


def fmt(xs):
    xs = [x for x in xs if x is not None]
    if not xs:
        return "–"
    std = statistics.stdev(xs) if len(xs) > 1 else 0.0
    return f"{statistics.mean(xs):.2f} ± {std:.2f}"


def main(runs):
    groups = defaultdict(list)
    for run in runs:
        if not os.path.isdir(run):
            continue
        name = os.path.basename(os.path.normpath(run))
        evo = os.path.isfile(os.path.join(run, "run.toml"))
        curve = evolution_curve(run) if evo else train_curve(run)
        if not curve:
            continue
        with open(os.path.join(run, "curve.csv"), "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["env_steps", "fitness"])
            w.writerows(curve)
        groups[re.sub(r"-s\d+$", "", name)].append((curve, evolution_eval(run) if evo else fixed_eval(run)))
    print("| experiment | seeds | env steps (mean) | best fitness, mean ± std | per seed | mean action at the end |")
    print("|---|---|---|---|---|---|")
    for name, rows in sorted(groups.items()):
        finals = [c[-1][1] for c, _ in rows]
        steps = statistics.mean(c[-1][0] for c, _ in rows)
        per = ", ".join(f"{x:.2f}" for x in finals)
        print(f"| {name} | {len(rows)} | {steps:,.0f} | {fmt(finals)} | {per} | {fmt([e for _, e in rows])} |")


if __name__ == "__main__":
    main(sys.argv[1:])
