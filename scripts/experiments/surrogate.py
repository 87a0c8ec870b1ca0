#!/usr/bin/env python3
"""How well a run's surrogate ranked the children it chose, and what it cost.

Usage: scripts/experiments/surrogate.py RUN...

Per run: the mean over generations of the Spearman correlation between the children's
predictions (`predicted`) and the fitness they then scored in their first generation, the
median driver seconds and surrogate seconds per generation (`driver_secs`, `surrogate_secs` in
generation.json; older runs have no surrogate_secs), and the search's wall time."""
import json, os, statistics, sys


def ranks(xs):
    order = sorted(range(len(xs)), key=lambda i: xs[i])
    r = [0.0] * len(xs)
    for pos, i in enumerate(order):
        r[i] = float(pos)
    return r


def spearman(a, b):
    if len(a) < 3:
        return None
    ra, rb = ranks(a), ranks(b)
    ma, mb = statistics.mean(ra), statistics.mean(rb)
    num = sum((x - ma) * (y - mb) for x, y in zip(ra, rb))
    den = (sum((x - ma) ** 2 for x in ra) * sum((y - mb) ** 2 for y in rb)) ** 0.5
    return num / den if den else None


def generations(run):
    root = os.path.join(run, "generations")
    gens = sorted(int(g) for g in os.listdir(root) if g.isdigit())
    for g in gens:
        with open(os.path.join(root, str(g), "generation.json")) as f:
            yield json.load(f)


def main(runs):
    print("| run | generations | children's Spearman (mean ± std) | driver s / gen (median) | surrogate s / gen (median) | search wall min |")
    print("|---|---|---|---|---|---|")
    for run in runs:
        rhos, driver, surrogate, wall = [], [], [], 0.0
        recs = list(generations(run))
        for r in recs:
            kids = [s for s in r["species"] if s.get("born") == r["generation"] and s.get("predicted") is not None
                    and s.get("fitness") is not None]
            rho = spearman([s["predicted"] for s in kids], [s["fitness"] for s in kids])
            if rho is not None:
                rhos.append(rho)
            driver.append(r.get("driver_secs", 0.0))
            if r.get("surrogate_secs") is not None:
                surrogate.append(r["surrogate_secs"])
            wall += r.get("secs", 0.0)
        # The generation's seconds count its training and writing; the selection before it is in
        # driver_secs only, so the wall time is about their sum less the overlap (small).
        wall += sum(driver)
        sd = statistics.stdev(rhos) if len(rhos) > 1 else 0.0
        rho = f"{statistics.mean(rhos):.2f} ± {sd:.2f}" if rhos else "-"
        sur = f"{statistics.median(surrogate):.2f}" if surrogate else "-"
        print(f"| {run} | {len(recs)} | {rho} | {statistics.median(driver):.2f} | {sur} | {wall / 60:.1f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
