"""`dlgjk check`: a planned path from a CSV or ROS trajectory file
(`checking.path_files`), checked state by state and, with `--segments`, between
states."""

from __future__ import annotations

import json
import math

from ..checking.limits import InvalidJointValueError, validate_q
from ..checking.path_files import Trajectory, parse_fixed, path_format, read_path_file
from ..checking.paths import check_path
from ..learning.cascade import DLGJK
from ..learning.model_file import model_path
from .options import add_fixed, robot_from_args


def add_parser(sub, parents) -> None:
    """`dlgjk check` and its flags (`parents()`: fresh parent parsers)."""
    p = sub.add_parser(
        "check", parents=parents(), help="check a planned path: CSV or ROS trajectory (YAML, JSON)"
    )
    p.add_argument(
        "path",
        help="PATH.csv (header of joint names, one row per state) or PATH.yaml / .yml / "
        ".json (ROS JointTrajectory, MoveIt RobotTrajectory or DisplayTrajectory; SI units)",
    )
    p.add_argument("--motor-units", action="store_true", help="CSV: mm and degrees")
    add_fixed(p)
    p.add_argument("--segments", action="store_true", help="certify between states")
    p.add_argument(
        "--exact", action="store_true", help="global GJK instead of DLGJK (always for URDF robots)"
    )
    p.add_argument("--on-invalid", choices=["raise", "collision"], default="raise")
    p.set_defaults(func=run)


def run(args) -> int:
    """Check the path file: every state, and with `--segments` between states; print the
    figures (text or JSON) and return the exit code (`_exit_code`)."""

    path_format(args.path)  # an unknown suffix is refused before the robot loads
    fixed = parse_fixed(args.fixed, args.path)
    robot = robot_from_args(args)
    path = read_path_file(robot, args.path, motor_units=args.motor_units, fixed=fixed)
    q = path.positions
    if args.on_invalid == "raise":
        try:
            validate_q(robot, q)
        except InvalidJointValueError as err:
            raise ValueError(
                invalid_state_message(args.path, path, err, fixed, motor_units=args.motor_units)
            ) from None
    checker = _checker(robot, args)
    try:
        res = check_path(
            robot,
            q,
            checker=checker,
            segments=args.segments,
            on_invalid=args.on_invalid,
            progress=not args.no_progress,
        )
    except ValueError as err:  # name the file too
        raise ValueError(f"{args.path}: {err}") from None
    out = _figures(robot, args, path, fixed, res, checker)
    if args.json:
        print(json.dumps(out))
    else:
        _print_text(out, args, path, res)
    return _exit_code(out, args, res)


def _checker(robot, args):
    """DLGJK with the shipped certified models where the robot has them and neither
    `--exact` nor `--segments` is given (segments need every state's exact clearance:
    the first level would save nothing), else None (exact GJK on every state)."""

    shipped = robot.has_motor_grid and all(model_path(robot, p).is_file() for p in robot.pairs)
    if not shipped and not args.exact and not args.json:
        print(
            f"(robot {robot.name!r} has no shipped certified DLNet models: "
            "exact GJK on every state)"
        )
    return DLGJK.pretrained(robot) if shipped and not (args.exact or args.segments) else None


def _figures(robot, args, path: Trajectory, fixed, res, checker) -> dict:
    """What `dlgjk check --json` prints."""
    first = None if res.first_collision < 0 else res.first_collision  # JSON's "none": null
    out = {
        "path": args.path,
        "states": len(path.positions),
        "colliding_states": int(res.collision.sum()),
        "first_collision": first,
        "first_collision_time": None if first is None else path.time_at(first),
        "ignored_joints": list(path.ignored_joints),
        "fixed": fixed,
        "pinned_joints": dict(path.pinned or {}),  # joint -> "--fixed", "trajectory_start", "home"
        "gjk_calls": {"-".join(p): int(c) for p, c in zip(robot.pairs, res.gjk_calls, strict=True)},
        "collision": res.collision.astype(int).tolist(),
        "certified": res.certified,
        "checker": "dlgjk" if checker is not None else "exact",
    }
    if args.segments:
        assert res.segment_certified is not None  # segment mode
        out["uncertified_segments"] = res.uncertified
        out["segments_certified"] = int(res.segment_certified.sum())
        span = None
        if res.uncertified and path.time_from_start is not None:
            i, t0, t1 = res.uncertified[0]
            span = [path.time_at(i, t0), path.time_at(i, t1)]
        out["first_uncertified_time"] = span and span[0]
        out["first_uncertified_time_interval"] = span
    return out


def _print_text(out: dict, args, path: Trajectory, res) -> None:
    """`dlgjk check`'s text: states, collisions, GJK calls, ignored joints, segments."""
    first = ""
    if out["first_collision"] is not None:
        first = f" (first at {out['first_collision']}{_seconds(out['first_collision_time'])})"
    print(
        f"{args.path}: {out['states']} states, {out['colliding_states']} colliding{first}; "
        f"GJK calls {out['gjk_calls']}"
    )
    if path.ignored_joints:
        print(f"  ignored (not joints of the robot): {list(path.ignored_joints)}")
    if args.segments:
        print(
            f"  segments certified free: {out['segments_certified']} of {out['states'] - 1}; "
            f"uncertified: {res.uncertified[:10]}"
            f"{_seconds(out['first_uncertified_time'], 'first from ')}"
        )


def invalid_state_message(
    file, path: Trajectory, err: InvalidJointValueError, fixed, *, motor_units=False, hint=True
) -> str:
    """`FILE: state 2 (line 4): LF.lift = 0.9 m is outside its limits [0, 0.5] m; ...`:
    `validate_q`'s refusal of a path file's states in the command line's terms: the
    state's index and place in the file (or the `--fixed` item), the value in the
    file's units, and, where `hint`, `--on-invalid collision`."""
    (state,) = err.state
    source = (path.pinned or {}).get(err.joint, "--fixed" if err.joint in fixed else None)
    if source == "trajectory_start":  # the file's start state, the same in every state
        return f"{file}: trajectory_start.joint_state {err.joint}: {err.describe()}"
    if source is not None:  # --fixed (home values are inside the limits)
        return f"{file}: --fixed {err.joint}: {err.describe()}"
    text = f"{file}: state {state} ({path.state_field(state)}): {err.describe()}"
    if motor_units and math.isfinite(err.value):
        written = err.value * 1000 if err.unit == "m" else math.degrees(err.value)
        text += f" (the file's {written:.6g} {'mm' if err.unit == 'm' else 'degrees'})"
    text += f"; {err.count} invalid state(s)"
    if hint:
        text += ". Pass --on-invalid collision to report such states as colliding instead"
    return text


def _seconds(t: float | None, before: str = "") -> str:
    return "" if t is None else f", {before}t = {t:.6g} s"


def _exit_code(out: dict, args, res) -> int:
    """0: every state free and (with --segments) every segment certified; else 3."""
    free = out["colliding_states"] == 0 and (not args.segments or not res.uncertified)
    return 0 if free else 3
