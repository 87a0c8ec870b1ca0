#!/usr/bin/env python3
"""Why a grown child scores below its parent: the parent's policy (mean action, seeded episodes)
on the parent's body, on the child's body, on the child with its new actuators powerless, and on
the child with its new limbs as ghosts (no mass, no contact, no power). When the ghost child does
as well as the parent, the inherited policy copes with the new graph and the physics of the new
limb is what breaks the gait; when only the powerless one does, its actuation does.

For every growth child (add-node, add-graph) born in generations FROM.. of a run whose parent's
folder is still there. Standard library and the nge binary only.

Usage: growth.py [--from G] [--limit N] RUN_DIR   (NGE: the binary, default target/release/nge)"""
import json, os, subprocess, sys, tempfile
import xml.etree.ElementTree as ET

NGE = os.environ.get("NGE", "target/release/nge")


def mean_action(run, policy_dir, xml):
    """Mean-action returns of two seeded episodes, as the experiments' evaluation."""
    cfg = json.load(open(os.path.join(policy_dir, "job.json")))["task"]["name"]
    short = os.path.join(os.path.dirname(run.rstrip("/")), "short.toml")
    cmd = [NGE, "rollout", xml, "--task", cfg, "--policy", policy_dir, "--episodes", "2", "--seed", "100", "--json"]
    if os.path.exists(short):
        cmd += ["--task-config", short]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        return None
    r = json.loads(out.stdout)["returns"]
    return sum(r) / len(r)


def named(root, tag):
    return {e.get("name"): e for e in root.iter(tag) if e.get("name")}


def variants(parent_xml, child_xml):
    """The child with its new actuators powerless, and with its new bodies' geoms as ghosts too."""
    parent, child = ET.fromstring(parent_xml), ET.fromstring(child_xml)
    old_acts = {n for tag in ("motor", "position", "general") for n in named(parent, tag)}
    for tag in ("motor", "position", "general"):
        for name, a in named(child, tag).items():
            if name not in old_acts:
                a.set("gear", "1e-6")
    powerless = ET.tostring(child, encoding="unicode")
    old_bodies = set(named(parent, "body"))
    for name, b in named(child, "body").items():
        if name not in old_bodies:
            for g in b.findall("geom"):
                g.set("contype", "0")
                g.set("conaffinity", "0")
                g.set("density", "0.001")
                g.attrib.pop("mass", None)
    return powerless, ET.tostring(child, encoding="unicode")


def main(argv):
    start, limit = 0, 20
    while argv and argv[0].startswith("--"):
        flag, value, argv = argv[0], int(argv[1]), argv[2:]
        start, limit = (value, limit) if flag == "--from" else (start, value)
    run = argv[0]
    recs = [json.loads(l) for l in open(os.path.join(run, "genealogy.jsonl"))]
    gen = lambda g, i: os.path.join(run, "generations", str(g), i)
    print("| gen | op | parent on parent | on child | child powerless | child ghost |")
    print("|---|---|---|---|---|---|")
    shown = 0
    for r in recs:
        op = r["mutation"].get("op")
        if r["born"] != r["generation"] or r["generation"] < max(start, 1) or op not in ("add-node", "add-graph"):
            continue
        p, c = gen(r["generation"] - 1, r["parent"]), gen(r["generation"], r["id"])
        if not (os.path.exists(os.path.join(p, "policy.safetensors")) and os.path.exists(os.path.join(c, "species.xml"))):
            continue
        pxml, cxml = open(os.path.join(p, "species.xml")).read(), open(os.path.join(c, "species.xml")).read()
        with tempfile.TemporaryDirectory() as tmp:
            paths = []
            for name, text in zip(("powerless", "ghost"), variants(pxml, cxml)):
                paths.append(os.path.join(tmp, name + ".xml"))
                open(paths[-1], "w").write(text)
            scores = [mean_action(run, p, x) for x in (os.path.join(p, "species.xml"), os.path.join(c, "species.xml"), *paths)]
        cells = " | ".join("-" if s is None else "%.0f" % s for s in scores)
        print("| %d | %s | %s |" % (r["generation"], op, cells))
        shown += 1
        if shown >= limit:
            break


if __name__ == "__main__":
    main(sys.argv[1:])
