#!/usr/bin/env python3
"""The hand walker without its knees, its feet, or both, as the sections of docs/RESULTS.md train
and plan them: knees welded (their hinges limited to +-0.1 degrees, their motors removed), feet
removed (the foot bodies and the ankle motors), and stilts (both).

Usage: walker_variants.py OUTDIR [WALKER_XML]
  Writes OUTDIR/welded.xml, OUTDIR/footless.xml and OUTDIR/stilts.xml from WALKER_XML
  (default: assets/walker.xml beside this script's repository)."""
import os, sys
import xml.etree.ElementTree as ET

HERE = os.path.dirname(os.path.abspath(__file__))
VARIANTS = {"welded.xml": (True, False), "footless.xml": (False, True), "stilts.xml": (True, True)}


def variant(source, weld, footless):
    """The walker's tree with its knees welded and/or its feet removed."""
    root = ET.fromstring(source)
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
        if (weld and name.endswith("_knee")) or (footless and name.endswith("_ankle")):
            actuators.remove(motor)
    return ET.ElementTree(root)


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    src = sys.argv[2] if len(sys.argv) > 2 else os.path.join(HERE, "..", "..", "assets", "walker.xml")
    os.makedirs(out, exist_ok=True)
    text = open(src).read()
    for name, (weld, footless) in VARIANTS.items():
        variant(text, weld, footless).write(os.path.join(out, name))
        print("wrote", os.path.join(out, name))


if __name__ == "__main__":
    main()
