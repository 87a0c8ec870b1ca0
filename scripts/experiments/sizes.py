#!/usr/bin/env python3
"""How a search's bodies and operators evolve: per run, the children's operators (after pruning)
and, every STEP generations, the best species' fitness and body count and the population's mean
body count. Standard library only.

Usage: sizes.py [--step N] RUN_DIR..."""
import json, os, sys
from collections import Counter


def bodies(xml_path):
    """Bodies of a species' robot (its root included); -1 when the file is gone."""
    try:
        with open(xml_path) as f:
            return f.read().count("<body")
    except OSError:
        return -1


def generations(run):
    g = 0
    while os.path.isfile(os.path.join(run, "generations", str(g), "generation.json")):
        with open(os.path.join(run, "generations", str(g), "generation.json")) as f:
            yield g, json.load(f)
        g += 1


def summarize(run, step):
    ops, rows = Counter(), []
    for g, rec in generations(run):
        for s in rec["species"]:
            m = s["mutation"]
            if g > 0 and s["born"] == g:
                ops[m.get("op", m.get("kind")) if isinstance(m, dict) else m] += 1
        if g % step == 0:
            valid = [s for s in rec["species"] if s["fitness"] is not None]
            if not valid:
                continue
            best = max(valid, key=lambda s: s["fitness"])
            size = lambda s: bodies(os.path.join(run, "generations", str(g), s["id"], "species.xml"))
            mean = sum(size(s) for s in valid) / len(valid)
            rows.append(f"g{g}: best {best['fitness']:.0f} ({size(best)} bodies), mean {mean:.1f} bodies")
    total = sum(ops.values()) or 1
    mix = ", ".join(f"{k} {v} ({100 * v / total:.0f}%)" for k, v in ops.most_common())
    print(f"{run}\n  children: {mix}\n  " + "\n  ".join(rows))


if __name__ == "__main__":
    args = sys.argv[1:]
    step = 10
    if args[:1] == ["--step"]:
        step, args = int(args[1]), args[2:]
    for run in args:
        summarize(run, step)
