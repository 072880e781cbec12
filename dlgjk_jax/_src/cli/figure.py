"""`dlgjk figure`: the robot's colliders at its home, drawn to a PNG."""

from __future__ import annotations

import json
import pathlib

from ..tools.plotting import save_home_figure
from .options import robot_from_args


def add_parser(sub, parents) -> None:
    """`dlgjk figure` and its flags (`parents()`: fresh parent parsers)."""
    p = sub.add_parser("figure", parents=parents(), help="draw the robot's colliders to PNG")
    p.add_argument("--out", help="PNG file (default: ROBOT_home.png)")
    p.set_defaults(func=run)


def run(args) -> int:

    robot = robot_from_args(args)
    out = pathlib.Path(args.out or f"{robot.name}_home.png")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OSError(f"--out {out}: cannot create its folder: {err}") from err
    save_home_figure(robot, str(out))
    print(json.dumps({"figure": str(out)}) if args.json else f"wrote {out}")
    return 0
