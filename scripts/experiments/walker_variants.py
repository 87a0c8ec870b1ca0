#!/usr/bin/env python3
"""The hand walker without its knees, its feet, or both, as the sections of docs/RESULTS.md train
and plan them: knees welded (their hinges limited to +-0.1 degrees, their motors removed), feet
removed (the foot bodies and the ankle motors), stilts (both), and one leg (the left leg's
bodies and motors removed: the one-legged plan the searches grow).

Usage: walker_variants.py OUTDIR [WALKER_XML]
  Writes OUTDIR/welded.xml, footless.xml, stilts.xml and oneleg.xml from WALKER_XML
  (default: assets/walker.xml beside this script's repository)."""
import os, sys
import xml.etree.ElementTree as ET

HERE = os.path.dirname(os.path.abspath(__file__))
VARIANTS = {
    "welded.xml": (True, False, False),
    "footless.xml": (False, True, False),
    "stilts.xml": (True, True, False),
    "oneleg.xml": (False, False, True),
}


def variant(source, weld, footless, one_leg=False):
    """The walker's tree with its knees welded, its feet removed and/or its left leg removed."""
    root = ET.fromstring(source)
    if one_leg:
        for parent in list(root.iter("body")):
            for child in [c for c in parent if c.tag == "body" and c.get("name") == "left_thigh"]:
                parent.remove(child)
    for leg in (b for b in root.iter("body") if b.get("name", "").endswith("_leg")):
        if footless:
            for child in [c for c in leg if c.tag == "body"]:
                leg.remove(child)
        if weld:
            for joint in leg.findall("joint"):
                joint.set("range", "-0.1 0.1")
    actuators = root.find("actuator")
    for motor in list(actuators):
        name = motor.get("joint", "")
        cut = (weld and name.endswith("_knee")) or (footless and name.endswith("_ankle"))
        if cut or (one_leg and name.startswith("left_")):
            actuators.remove(motor)
    return ET.ElementTree(root)


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    src = sys.argv[2] if len(sys.argv) > 2 else os.path.join(HERE, "..", "..", "assets", "walker.xml")
    os.makedirs(out, exist_ok=True)
    text = open(src).read()
    for name, (weld, footless, one_leg) in VARIANTS.items():
        variant(text, weld, footless, one_leg).write(os.path.join(out, name))
        print("wrote", os.path.join(out, name))


if __name__ == "__main__":
    main()
