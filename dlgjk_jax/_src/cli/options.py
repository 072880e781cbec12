"""The options every `dlgjk` command takes (the robot options, and the output options
`--json`, `--no-progress`, `--debug`, `--no-compilation-cache`), the one robot loader
behind them, and `--fixed` of the commands that read path files.

    --robot NAME | FILE.toml | FILE.urdf | example:NAME
    --arms NAME=PATTERN[,PATTERN...][,NAME=PATTERN...]   (repeatable)
    --srdf FILE | package
    --package-dir FOLDER                                  (repeatable)
    --pairs whole | arms
    --scene FILE
    --self-collision
    --max-vertices N
    --geometry auto | hull | decomposed
    --tolerance-mm MM

`--arms` groups a URDF's links into arms by shell-style patterns over link names: an
item `NAME=PATTERN` starts the arm NAME, a following item without `=` adds a pattern
to it (within the same `--arms` value, which must start with `NAME=`), and `--arms`
may be repeated (`--arms left=arm_left_*,hand_left_* --arms
right=arm_right_*,hand_right_*`). An example robot has its own arms; `--arms`
replaces them. `--srdf package` takes an example robot's own SRDF.
"""

from __future__ import annotations

import argparse

from ..checking.loading import load_robot
from ..robots.examples import example_urdf
from ..robots.io import MJCF_SUFFIXES
from ..robots.types import is_scene_pair

ARMS_HELP = (
    "URDF arm groups: NAME=PATTERN[,PATTERN...], shell-style patterns over link names; "
    "an item without '=' adds a pattern to the arm before it in the same value; "
    "repeatable. "
    "Example: --arms left=arm_left_*,hand_left_* --arms right=arm_right_*,hand_right_*"
)


def robot_parser() -> argparse.ArgumentParser:
    """A parent parser holding the robot options (`argparse` `parents=[...]`)."""
    parent = argparse.ArgumentParser(add_help=False)
    group = parent.add_argument_group("robot")
    group.add_argument(
        "--robot",
        default="four_arm",
        help="a shipped name (four_arm), FILE.toml, FILE.urdf or FILE.xml (MJCF; both with "
        "--arms), example:NAME (example-robot-data: baxter, pr2, tiago_dual, talos, ...) or "
        "robosuite:NAME (robosuite's MJCF robots: baxter, tiago, two_panda, ...) or "
        "menagerie:NAME (MuJoCo Menagerie's, with mujoco-menagerie)",
    )
    group.add_argument("--arms", action="append", metavar="NAME=PATTERN,...", help=ARMS_HELP)
    group.add_argument(
        "--srdf",
        metavar="FILE",
        help="URDF: SRDF whose <disable_collisions> pairs are skipped ('package': an "
        "example robot's own, its default where it ships one; 'none': no SRDF)",
    )
    group.add_argument(
        "--package-dir",
        action="append",
        metavar="FOLDER",
        help="URDF: a folder holding the packages of package:// meshes (repeatable; the "
        "installed example-robot-data is always searched)",
    )
    group.add_argument(
        "--pairs",
        choices=("whole", "arms"),
        default="whole",
        help="URDF: 'whole' (default): every link pair that can move apart, the links "
        "outside every arm as the group 'body', MoveIt's rule; 'arms': arm against arm "
        "only (the paper's check)",
    )
    group.add_argument(
        "--scene",
        metavar="FILE",
        help="obstacles and attached objects: a YAML/JSON scene or MoveIt .scene file, "
        "checked against every link (docs/scenes.md)",
    )
    group.add_argument(
        "--self-collision",
        action="store_true",
        help="URDF, with --pairs arms: also check each arm against itself",
    )
    _add_geometry_options(group)
    return parent


def parse_arms(values: list[str] | None) -> dict[str, list[str]] | None:
    """`{arm: [patterns]}` from the `--arms` values (see the module docstring).

    Raises:
      ValueError: an empty pattern, or a pattern before any `NAME=`.
    """
    if not values:
        return None
    arms: dict[str, list[str]] = {}
    for value in values:
        arm = None  # each value starts with NAME=: a forgotten NAME never merges two arms
        for item in value.split(","):
            name, eq, pattern = item.partition("=")
            if not eq:
                pattern = name
            else:
                arm = name.strip()
                if not arm:
                    raise ValueError(f"--arms {value!r}: an arm name is empty")
            if arm is None:
                raise ValueError(
                    f"--arms {value!r}: {item!r} comes before any NAME= in this --arms value"
                )
            pattern = pattern.strip()
            if not pattern:
                raise ValueError(f"--arms {value!r}: arm {arm!r} has an empty pattern")
            arms.setdefault(arm, []).append(pattern)
    return arms


def is_urdf_robot(robot: str) -> bool:
    """Whether `--robot` names a robot of linked bodies that takes the file options
    (`--arms` ...): a URDF (a `.urdf` file or `example:NAME`) or an MJCF robot (a
    `.xml`/`.mjcf` file or `robosuite:NAME`)."""
    text = str(robot)
    return text.startswith(("example:", "robosuite:", "menagerie:")) or text.lower().endswith(
        (".urdf",) + MJCF_SUFFIXES
    )


def _add_geometry_options(group) -> None:
    """`--max-vertices`, `--geometry`, `--tolerance-mm`: how URDF shapes become colliders."""
    group.add_argument(
        "--max-vertices",
        type=_vertex_bound,
        metavar="N",
        help="URDF: vertex bound of each collider, >= 8 (default 256; fewer is faster and "
        "coarser: each collider still contains its mesh; `dlgjk robot` prints what each adds)",
    )
    group.add_argument(
        "--geometry",
        choices=("auto", "hull", "decomposed"),
        help="URDF meshes: 'hull' (default): one containing hull each; 'auto': convex pieces "
        "whose union contains the mesh where one hull adds more than --tolerance-mm; "
        "'decomposed': the pieces that add least (slower to load, more pairs to check)",
    )
    group.add_argument(
        "--tolerance-mm",
        type=_tolerance_mm,
        metavar="MM",
        help="URDF, --geometry auto: what one hull may add before the mesh is cut into "
        "pieces, millimetres (default 2)",
    )


def _vertex_bound(text: str) -> int:
    """`--max-vertices`: an integer >= 8 (a box's corners)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 8, got {text!r}") from None
    if value < 8:
        raise argparse.ArgumentTypeError(f"must be >= 8 (a box's 8 corners), got {value}")
    return value


def _tolerance_mm(text: str) -> float:
    """`--tolerance-mm`: a finite number >= 0, millimetres, read as metres."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected millimetres, got {text!r}") from None
    if not (value >= 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0 (mm), got {text}")
    return value / 1000.0


def urdf_options(args) -> dict:
    """`robot_from_urdf`'s keyword arguments from the robot options of `args`, the ones
    given only (`--srdf package` is `srdf=True`)."""
    options = {
        "arms": parse_arms(getattr(args, "arms", None)),
        "srdf": getattr(args, "srdf", None),
        "package_dirs": getattr(args, "package_dir", None),
        "self_collision": getattr(args, "self_collision", False) or None,
        "pairs": "arms" if getattr(args, "pairs", "whole") == "arms" else None,
        "max_vertices": getattr(args, "max_vertices", None),
        "geometry": getattr(args, "geometry", None),
        "geometry_tolerance": getattr(args, "tolerance_mm", None),
    }
    options["srdf"] = {"package": True, "none": False}.get(options["srdf"], options["srdf"])
    return {k: v for k, v in options.items() if v is not None}


def robot_from_args(args):
    """The `Robot` the robot options of `args` name (one loader for every command).

    Raises:
      ValueError (RobotFileError), KeyError, ImportError: bad options or files; the
        message names the option or file.
    """

    options = urdf_options(args)
    if options.get("srdf") is True and not str(args.robot).startswith("example:"):
        raise ValueError("--srdf package: only an example:NAME robot has its own SRDF")
    scene = getattr(args, "scene", None)
    if is_urdf_robot(args.robot):
        return load_robot(args.robot, scene=scene, **options)
    flags = {"arms": "--arms", "srdf": "--srdf", "package_dirs": "--package-dir"}
    flags |= {"self_collision": "--self-collision", "pairs": "--pairs"}
    flags |= {"max_vertices": "--max-vertices", "geometry": "--geometry"}
    flags |= {"geometry_tolerance": "--tolerance-mm"}
    given = [flags[k] for k, v in options.items() if v]
    if given:
        raise ValueError(f"--robot {args.robot}: {', '.join(given)} apply to URDF robots only")
    return load_robot(args.robot, scene=scene)


def grid_robot_from_args(args, why: str):
    """The `Robot` of `args` for a command that serves robots with a motor grid and
    shipped certified models (four_arm and TOML robots like it) only; a URDF robot is
    refused in one line from `--robot` alone, before it is loaded.

    Raises:
      ValueError: naming `--robot`, why and what to use instead; or `robot_from_args`'s.
    """
    refuse_urdf_robot(args, f"--robot {args.robot} is a URDF or MJCF robot: {why}")
    robot = robot_from_args(args)
    if not robot.has_motor_grid:
        raise ValueError(f"robot {robot.name!r} has no motor grid: {why}")
    return robot


def refuse_urdf_robot(args, message: str) -> None:
    """Raise ValueError(message) if `--robot` names a URDF robot, without loading it (an
    unknown example robot gets its own error first).

    Raises:
      ValueError: `message`. KeyError: an unknown `example:NAME`.
    """
    if str(args.robot).startswith("example:"):
        example_urdf(str(args.robot).removeprefix("example:"))
    if is_urdf_robot(args.robot):
        raise ValueError(message)


def pairs_arg(robot, pair: str | None) -> list[tuple[str, str]]:
    """`--pair` of the commands that learn or time a pair's model: one arm pair such as
    "LF-RF", "all" (the robot's pairs, its order), or None (the robot's first pair); a
    scene's pairs have no model (`robots.types.is_scene_pair`) and are not among them.

    Raises:
      ValueError: a scene's pair named, or an unknown pair (KeyError's message).
    """

    pairs = [p for p in robot.pairs if not is_scene_pair(p)]
    if pair is None:
        return pairs[:1]
    if pair == "all":
        return pairs
    chosen = robot.pairs[robot.pair_index(pair)]
    if is_scene_pair(chosen):
        raise ValueError(f"--pair {pair}: a scene's pair has no model; GJK checks it always")
    return [chosen]


def output_parser() -> argparse.ArgumentParser:
    """The output options of every command, as an argparse parent parser."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument("--json", action="store_true", help="machine-readable output")
    parent.add_argument("--no-progress", action="store_true", help="no progress bars")
    parent.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    parent.add_argument(
        "--no-compilation-cache",
        action="store_true",
        help="do not use the persistent XLA compilation cache "
        "(dlgjk_jax.enable_compilation_cache; or set DLGJK_COMPILATION_CACHE=0)",
    )
    return parent


def parents() -> list[argparse.ArgumentParser]:
    """Fresh parent parsers of every command: the robot options and the output options
    (argparse shares a parent's actions, so each command gets its own)."""
    return [robot_parser(), output_parser()]


def add_fixed(parser) -> None:
    """`--fixed NAME=VALUE` of the commands that read path files (`dlgjk check`, `view`)."""
    parser.add_argument(
        "--fixed",
        action="append",
        metavar="NAME=VALUE",
        help="pin a robot joint the file lacks to VALUE (SI units) or to its home "
        "(NAME=home) in every state; `--fixed home` pins every joint the file and its "
        "trajectory_start lack at home (mid-range); repeatable",
    )
