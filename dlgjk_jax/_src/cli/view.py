"""`dlgjk view`: the 3D view of a path, or of the robot's home, served to the browser."""

from __future__ import annotations

import json
import time

import numpy as np

from ..checking.limits import InvalidJointValueError, validate_q
from ..checking.path_files import parse_fixed, read_path_file
from ..checking.paths import demo_path, has_demo_path
from ..checking.verdicts import exact_collides
from ..robots.types import Robot
from ..tools.viewer import (
    MAX_VIEW_STATES,
    Viewer,
    check_address,
    import_viser,
    scene_state,
    shown_indices,
    view_home,
)
from .arg_types import (
    port,
    seconds,
)
from .check import invalid_state_message
from .options import add_fixed, robot_from_args


def add_parser(sub, parents) -> None:
    """`dlgjk view` and its flags (`parents()`: fresh parent parsers)."""
    view = sub.add_parser(
        "view",
        parents=parents(),
        help="3D view of a path (or the robot's home) in the browser: colliders, nearest "
        "pairs, verdicts (needs the view extra: viser)",
    )
    view.add_argument(
        "path", nargs="?", help="a path file as `dlgjk check` reads it (CSV, ROS YAML / JSON)"
    )
    add_fixed(view)
    view.add_argument("--demo", action="store_true", help="four_arm's 800-state demo path")
    view.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    view.add_argument(
        "--port", type=port, default=8080, help="port, 1 to 65535 (default 8080; 0: a free one)"
    )
    view.add_argument(
        "--duration",
        type=seconds,
        metavar="SECONDS",
        help="serve for SECONDS, then exit (default: until Ctrl-C)",
    )
    view.set_defaults(func=run)


def run(args) -> int:
    """Serve the 3D view of a path (or the robot's home) until Ctrl-C or `--duration`."""
    import_viser()
    check_address(args.host, args.port)
    if args.path and args.demo:
        raise ValueError("give a PATH or --demo, not both")
    robot = robot_from_args(args)
    q, times, title = _states(robot, args)
    q = validate_q(robot, np.asarray(q)).astype(np.float32)  # wrapped in float64, then cast
    # A path that fits on the slider is checked once, by scene_state; a longer one is
    # checked whole first (verdicts only), to pick the states shown (and its first
    # collision among them).
    collision = exact_collides(robot, q) if len(q) > MAX_VIEW_STATES else None
    index = np.arange(len(q)) if collision is None else shown_indices(collision)
    scene = scene_state(robot, q[index])
    collision = scene.collision if collision is None else collision
    viewer = Viewer(
        robot,
        scene,
        host=args.host,
        port=args.port,
        index=index,
        times=None if times is None else times[index],
        title=title,
    )
    hits = np.flatnonzero(collision)
    summary = {
        "url": viewer.url,
        "robot": robot.name,
        "states": len(q),
        "shown_states": len(index),
        "colliding_states": len(hits),
        "first_collision": int(hits[0]) if len(hits) else None,
    }
    if args.json:
        print(json.dumps(summary), flush=True)
    else:
        print(f"dlgjk view: serving {viewer.url}", flush=True)
        shown = f", {len(index)} shown" if len(index) < len(q) else ""
        print(
            f"{title}: {len(q)} state{'s' * (len(q) != 1)}{shown}, {len(hits)} colliding"
            + (f" (first at {hits[0]})" if len(hits) else "")
            + ("; Ctrl-C stops" if args.duration is None else ""),
            flush=True,
        )
    try:
        if args.duration is None:
            while True:
                time.sleep(3600)
        else:
            time.sleep(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.stop()
    return 0


def _states(robot, args):
    """(q (T, n_joints), times (T,) s or None, title) of what to show: `--demo`'s path,
    the path file, or the robot's home (a free state near it where it collides)."""
    if args.demo:
        if not has_demo_path(robot):
            raise ValueError(f"--demo shows four_arm's working path; robot {robot.name!r} has none")
        return demo_path(robot), None, "demo path"
    if args.path:
        q, times = path_states(robot, args.path, args.fixed)
        return q, times, str(args.path)
    home, title = view_home(robot)
    return home[None], None, title


def path_states(robot: Robot, path, fixed=None) -> tuple[np.ndarray, np.ndarray | None]:
    """(q (T, n_joints) SI, times (T,) seconds or None) of a path file (CSV or a ROS
    trajectory), read as `dlgjk check` reads it; `fixed`: `--fixed NAME=VALUE` items.

    Raises:
      ValueError: what `read_path_file` raises, or a NaN, infinite or out-of-limit
        value, named as `dlgjk check` names it (state, line or field, joint, limits).
    """

    fixed = parse_fixed(fixed, path)
    traj = read_path_file(robot, path, fixed=fixed)
    try:
        validate_q(robot, traj.positions)
    except InvalidJointValueError as err:  # dlgjk view has no --on-invalid
        raise ValueError(invalid_state_message(path, traj, err, fixed, hint=False)) from None
    return traj.positions, traj.time_from_start
