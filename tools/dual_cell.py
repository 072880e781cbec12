"""Write a dual-arm cell: two prefixed copies of one arm's URDF, side by side.

    .venv/bin/python tools/dual_cell.py [--arm panda] [--spacing 0.6] [--out FOLDER]

Reads example-robot-data's `panda_description/urdf/panda.urdf` and its SRDF, and writes
`dual_panda.urdf` and `dual_panda.srdf` (default: the package's `robots/cells/`, where
`example:dual_panda` reads them): a `world` link, and the arm twice, `left_` and
`right_` prefixed on every link and joint (mimic joints included), their bases fixed
`spacing` metres apart along y, facing the same way. The meshes stay `package://`
references into example-robot-data. The SRDF disables, in each copy, the pairs the
arm's own SRDF disables.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import xml.etree.ElementTree as ET

ROOT = pathlib.Path(__file__).resolve().parent.parent
CELLS = ROOT / "dlgjk_jax" / "_src" / "robots" / "cells"
ARMS = {"panda": ("panda_description/urdf/panda.urdf", "panda_description/srdf/panda.srdf")}
SIDES = (("left_", 0.5), ("right_", -0.5))
"""(prefix, y as a fraction of the spacing) of the two copies."""


def cell_urdf(arm: ET.Element, name: str, spacing: float) -> str:
    """The cell's URDF text from the arm's `<robot>` element."""
    links = {link.get("name") for link in arm.iter("link")}
    roots = links - {j.find("child").get("link") for j in arm.iter("joint")}
    (root,) = roots
    out = ET.Element("robot", name=name)
    ET.SubElement(out, "link", name="world")
    for prefix, y in SIDES:
        for element in arm:
            if element.tag not in ("link", "joint"):
                continue
            copy = ET.fromstring(ET.tostring(element))
            copy.set("name", prefix + copy.get("name"))
            for tag in ("parent", "child"):
                for ref in copy.iter(tag):
                    ref.set("link", prefix + ref.get("link"))
            for mimic in copy.iter("mimic"):
                mimic.set("joint", prefix + mimic.get("joint"))
            out.append(copy)
        mount = ET.SubElement(out, "joint", name=f"{prefix}mount", type="fixed")
        ET.SubElement(mount, "parent", link="world")
        ET.SubElement(mount, "child", link=prefix + root)
        ET.SubElement(mount, "origin", xyz=f"0 {y * spacing:.6g} 0", rpy="0 0 0")
    ET.indent(out)
    return '<?xml version="1.0"?>\n' + ET.tostring(out, encoding="unicode") + "\n"


def cell_srdf(arm_srdf: ET.Element, name: str) -> str:
    """The cell's SRDF text: each copy's disabled pairs, from the arm's SRDF."""
    out = ET.Element("robot", name=name)
    for prefix, _ in SIDES:
        for pair in arm_srdf.iter("disable_collisions"):
            ET.SubElement(out, "disable_collisions", link1=prefix + pair.get("link1"),
                          link2=prefix + pair.get("link2"),
                          reason=pair.get("reason", ""))  # fmt: skip
    ET.indent(out)
    return '<?xml version="1.0"?>\n' + ET.tostring(out, encoding="unicode") + "\n"


def cell_files(arm: str = "panda", spacing: float = 0.6) -> dict[str, str]:
    """{file name: text} of the cell of `arm` (a key of `ARMS`)."""
    sys.path.insert(0, str(ROOT))
    from dlgjk_jax._src.robots.robot_data import example_robots_folder

    robots = example_robots_folder()
    urdf, srdf = ARMS[arm]
    name = f"dual_{arm}"
    return {
        f"{name}.urdf": cell_urdf(ET.parse(robots / urdf).getroot(), name, spacing),
        f"{name}.srdf": cell_srdf(ET.parse(robots / srdf).getroot(), name),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", choices=sorted(ARMS), default="panda")
    parser.add_argument("--spacing", type=float, default=0.6, help="metres between the bases")
    parser.add_argument("--out", type=pathlib.Path, default=CELLS)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for file, text in cell_files(args.arm, args.spacing).items():
        (args.out / file).write_text(text)
        print(args.out / file)
    return 0


if __name__ == "__main__":
    sys.exit(main())
