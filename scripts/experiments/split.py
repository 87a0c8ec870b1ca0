#!/usr/bin/env python3
"""What a knee costs a body at birth, before it has trained: a species' own policy (mean action,
seeded episodes, growth.py's evaluation) on its body, and on copies of it where one limb is cut
in two at its middle with a hinge between the halves (the same shape, a new joint), from almost
rigid to a working knee, and with a stub instead: a new node at the limb's far end with no mass,
no contact and no power (the graph changes, the physics does not). The stub measures what the
new node alone does to the policy; the rigid split adds the halved limb's attributes; the
working knees add the physics of a joint in the limb.

Usage: split.py SPECIES_DIR LIMB...
  SPECIES_DIR: a generation's species folder, RUN/generations/G/ID (species.xml, policy, job.json);
  RUN/../short.toml is used when there. LIMB: a body of the species whose geom has a fromto.
  NGE: the binary, default target/release/nge."""
import os, sys, tempfile
import xml.etree.ElementTree as ET

sys.dont_write_bytecode = True  # no __pycache__ beside the scripts
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from growth import mean_action  # noqa: E402

# (name, hinge range in degrees, gear of the new motor)
KNEES = [
    ("split, rigid (±0.1°, powerless)", "-0.1 0.1", "0.001"),
    ("split, ±2°", "-2 2", "30"),
    ("split, ±30°", "-30 30", "30"),
    ("split, 0 to 60°", "0 60", "30"),
    ("split, −60 to 0°", "-60 0", "30"),
]


def limb_parts(root, limb):
    """The limb's body, its capsule geom and the geom's far end."""
    body = next((b for b in root.iter("body") if b.get("name") == limb), None)
    geom = None if body is None else next((g for g in body.findall("geom") if g.get("fromto")), None)
    if geom is None:
        sys.exit("split.py: no body %r with a fromto geom in the species" % limb)
    end = [float(v) for v in geom.get("fromto").split()[3:6]]
    return body, geom, end


def add_child(root, body, name, pos, rng, gear, geom_attrs):
    """A child body at `pos` with a hinge about y, one capsule and a motor."""
    child = ET.SubElement(body, "body", name=name, pos=" ".join("%g" % v for v in pos))
    joint = dict(name=name + "_joint", type="hinge", pos="0 0 0", axis="0 1 0", range=rng, limited="true")
    ET.SubElement(child, "joint", joint)
    ET.SubElement(child, "geom", dict(geom_attrs, name=name + "_geom"))
    ET.SubElement(root.find("actuator"), "motor", name=name + "_act", joint=name + "_joint", gear=gear,
                  ctrllimited="true", ctrlrange="-1 1")


def split(xml, limb, rng, gear):
    """The limb cut at its middle, the far half on a new hinge."""
    root = ET.fromstring(xml)
    body, geom, end = limb_parts(root, limb)
    half = [v / 2 for v in end]
    geom.set("fromto", "0 0 0 " + " ".join("%g" % v for v in half))
    attrs = {k: v for k, v in geom.attrib.items() if k != "name"}
    add_child(root, body, limb + "_knee", half, rng, gear, attrs)
    return ET.tostring(root, encoding="unicode")


def stub(xml, limb):
    """A node at the limb's far end without mass, contact or power."""
    root = ET.fromstring(xml)
    body, _, end = limb_parts(root, limb)
    attrs = dict(type="capsule", fromto="0 0 0 0.001 0 -0.001", size="0.005", contype="0",
                 conaffinity="0", density="0.001")
    add_child(root, body, limb + "_stub", end, "-0.1 0.1", "0.001", attrs)
    return ET.tostring(root, encoding="unicode")


def main(argv):
    if len(argv) < 2:
        sys.exit(__doc__)
    species, limbs = argv[0], argv[1:]
    run = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(species))))
    xml = open(os.path.join(species, "species.xml")).read()
    for limb in limbs:
        limb_parts(ET.fromstring(xml), limb)  # every limb exists before anything runs
    print("| body | " + " | ".join(limbs) + " |")
    print("|---|" + "---|" * len(limbs))
    rows = [("stub", lambda l: stub(xml, l))]
    rows += [(n, lambda l, r=r, g=g: split(xml, l, r, g)) for n, r, g in KNEES]
    parent = mean_action(run, species, os.path.join(species, "species.xml"))
    print("| parent | %s |" % " | ".join(["-" if parent is None else "%.0f" % parent] * len(limbs)))
    with tempfile.TemporaryDirectory() as tmp:
        for name, make in rows:
            cells = []
            for limb in limbs:
                path = os.path.join(tmp, "v.xml")
                open(path, "w").write(make(limb))
                s = mean_action(run, species, path)
                cells.append("-" if s is None else "%.0f" % s)
            print("| %s | %s |" % (name, " | ".join(cells)))


if __name__ == "__main__":
    main(sys.argv[1:])
