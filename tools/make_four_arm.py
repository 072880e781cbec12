"""Write `dlgjk_jax/_src/robots/four_arm.toml`, the paper's four-manipulator robot.

The joint table and the D-H rows of LF and RF are the paper's Table 1 and Table 2
verbatim. The collider point sets are this project's model: the paper's own
SolidWorks-measured point sets (its Fig. 5) are not published. They are built here
deterministically (fixed seed), sized from the D-H lengths (346 mm upper arm,
182 mm elbow offset), with irregular outer surfaces: polygonal cross-sections whose
radii vary around the circumference, chamfered ends and a bulge on the upper arm.

Run from the repository root:  python tools/make_four_arm.py
"""

from __future__ import annotations

import pathlib

import numpy as np

OUT = pathlib.Path(__file__).resolve().parents[1] / "dlgjk_jax/_src/robots/four_arm.toml"
SEED = 20230103  # Sensors 23(1):523, published 3 January 2023.


def _ring(rng, center, axis, radius, n, jitter):
    """n points on an irregular polygon around `axis` through `center` (mm)."""
    axis = np.asarray(axis, float)
    axis /= np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    angles = 2 * np.pi * (np.arange(n) + 0.5 * rng.uniform(-0.3, 0.3, n)) / n
    radii = radius * (1.0 + jitter * rng.uniform(-1.0, 1.0, n))
    return np.asarray(center) + radii[:, None] * (
        np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * w
    )


def _octagon(center_x, half_y, half_z, chamfer):
    """Chamfered-rectangle cross-section of the upper arm at x = center_x (mm)."""
    cy, cz = half_y - chamfer, half_z - chamfer
    yz = [
        (half_y, cz),
        (cy, half_z),
        (-cy, half_z),
        (-half_y, cz),
        (-half_y, -cz),
        (-cy, -half_z),
        (cy, -half_z),
        (half_y, -cz),
    ]
    return np.array([[center_x, y, z] for y, z in yz])


def colliders(rng):
    """The three convex colliders of one arm, in its T2 frame (mm).

    T2 frame: origin at the elbow end of the upper arm, x along the upper arm
    (the shoulder axis passes through (-346, y, 0) along y), z along the
    182 mm elbow offset towards frame 3.
    """
    shoulder_axis = np.array([0.0, 1.0, 0.0])
    shoulder = np.vstack(
        [
            _ring(rng, (-346.0, -50.0, 0.0), shoulder_axis, 68.0, 10, 0.05),
            _ring(rng, (-346.0, 5.0, 0.0), shoulder_axis, 80.0, 10, 0.06),
            _ring(rng, (-346.0, 60.0, 0.0), shoulder_axis, 72.0, 10, 0.05),
        ]
    )
    upper = np.vstack(
        [
            _octagon(-300.0, 45.0, 50.0, 14.0),
            _octagon(-170.0, 47.0, 52.0, 16.0) + rng.uniform(-2.0, 2.0, (8, 3)),
            _octagon(-40.0, 38.0, 42.0, 11.0),
        ]
    )
    elbow_axis = np.array([0.0, 0.0, 1.0])
    elbow = np.vstack(
        [
            _ring(rng, (0.0, 0.0, -45.0), elbow_axis, 55.0, 10, 0.05),
            _ring(rng, (0.0, 0.0, 91.0), elbow_axis, 64.0, 10, 0.06),
            _ring(rng, (0.0, 0.0, 222.0), elbow_axis, 58.0, 10, 0.05),
        ]
    )
    return {"shoulder_housing": shoulder, "upper_arm": upper, "elbow_housing": elbow}


def _fmt_points(points):
    rows = ",\n".join(f"  [{x:.1f}, {y:.1f}, {z:.1f}]" for x, y, z in points)
    return f"[\n{rows},\n]"


# (theta offset deg, d offset mm, a mm, alpha deg) per joint, Table 2 of the paper.
def _dh(a1, theta2_offset):
    return [
        (90.0, 780.0, a1, 90.0),
        (theta2_offset, 351.0, 346.0, -90.0),
        (0.0, 182.0, 0.0, 90.0),
        (0.0, 0.0, 0.0, 0.0),
    ]


ARMS = {
    "LS": (
        _dh(-575.0, -90.0),
        "ASSUMPTION (the paper gives no D-H rows for LS): RF's rows "
        "with a1 = -575 mm, i.e. the image of RS under the 180-degree rotation about the "
        "base x axis that also maps RF onto LF.",
    ),
    "LF": (_dh(-125.0, 90.0), "Table 2 of the paper, verbatim."),
    "RF": (_dh(125.0, -90.0), "Table 2 of the paper, verbatim."),
    "RS": (
        _dh(575.0, 90.0),
        "ASSUMPTION (the paper gives no D-H rows for RS): LF's rows "
        "with a1 = +575 mm, a side arm 450 mm outboard of RF on the same front plate.",
    ),
}
JOINTS = [  # name, type, lower, upper, step (Table 1: mm for the lift, degrees otherwise)
    ("lift", "prismatic", 0.0, 500.0, 10.0),
    ("shoulder", "revolute", -90.0, 90.0, 0.5),
    ("elbow", "revolute", -90.0, 90.0, 0.5),
    ("wrist", "revolute", -90.0, 90.0, 0.5),
]


def main():
    rng = np.random.default_rng(SEED)
    shapes = colliders(rng)  # one model, shared by all four arms (they are identical arms)
    out = [
        "# The four-manipulator mobile handling robot of Sensors 23(1):523 (2023).",
        "# Written by tools/make_four_arm.py; edit that script, not this file.",
        "# Format: see docs/robot-format.md.",
        'name = "four_arm"',
        'description = "Four-arm mobile handling robot (LS, LF, RF, RS), paper Tables 1 and 2"',
        'pairs = [["LF", "RF"], ["RF", "RS"], ["LF", "LS"]]',
        "",
        "[units]",
        'length = "mm"',
        'angle = "deg"',
        "",
    ]
    for arm, (rows, note) in ARMS.items():
        out += ["[[arms]]", f'name = "{arm}"', f'source = "{note}"', ""]
        for (jname, jtype, lo, hi, step), (theta, d, a, alpha) in zip(JOINTS, rows, strict=True):
            out += [
                "[[arms.joints]]",
                f'name = "{jname}"',
                f'type = "{jtype}"',
                f"lower = {lo}",
                f"upper = {hi}",
                f"step = {step}",
                f"theta = {theta}",
                f"d = {d}",
                f"a = {a}",
                f"alpha = {alpha}",
                "",
            ]
        for cname, pts in shapes.items():
            out += [
                "[[arms.colliders]]",
                f'name = "{cname}"',
                "frame = 2",
                f"points = {_fmt_points(pts)}",
                "",
            ]
    OUT.write_text("\n".join(out))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
