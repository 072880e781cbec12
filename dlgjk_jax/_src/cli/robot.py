"""`dlgjk robot`: a robot's collision links, their chain from the root, joint and arm, and
arm patterns suggested from the kinematic tree."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import warnings

from ..checking.pair_survey import (
    ALWAYS_FRACTION,
    SURVEY_STATES,
    AlwaysCollidingWarning,
    nearly_always_colliding,
    srdf_lines,
)
from ..robots.examples import EXAMPLE_ROBOTS, example_urdf
from ..robots.link_survey import suggest_arms, survey_links
from ..robots.types import BODY_GROUP, RobotFileError
from .arg_types import non_negative
from .options import parse_arms, robot_from_args


def add_parser(sub, parents) -> None:
    """`dlgjk robot` and its flags (`parents()`: fresh parent parsers)."""
    p = sub.add_parser(
        "robot",
        parents=parents(),
        help="list a robot's collision links: chain from the root, joint, arm",
    )
    p.add_argument("file", nargs="?", help="a .urdf file (same as --robot FILE)")
    p.add_argument(
        "--samples",
        type=non_negative,
        default=SURVEY_STATES,
        help="states sampled to find collider pairs that collide in almost every state "
        f"(default {SURVEY_STATES:,}; 0: skip)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    """List a robot's collision links (URDF: every one, with chain, joint and arm; and
    without `--arms`, arms suggested from the kinematic tree), and the collider pairs
    that collide in almost every sampled state."""
    if args.file:
        if args.robot != "four_arm":
            raise ValueError(f"give the robot once: {args.file} or --robot {args.robot}")
        args = argparse.Namespace(**{**vars(args), "robot": args.file})
    rows, path, suggestion, loaded = _links(args)
    _label_body(rows, loaded)
    _label_added(rows, loaded)
    always = _always_colliding(loaded, args.samples)
    checked = _checked_pairs(loaded)
    if args.json:
        out = {"robot": str(path), "links": rows}
        if loaded is not None:
            out["joints"] = list(loaded.joint_names)
            out["pairs"] = checked
        if suggestion is not None:
            out["suggested_arms"] = suggestion.option()
        if always is not None:
            out["nearly_always_colliding"] = [p._asdict() for p in always]
        print(json.dumps(out, indent=2))
        return 0
    kind = "collider(s)" if rows and rows[0]["geometry"] == ["hull"] else "collision link(s)"
    print(f"{path}: {len(rows)} {kind}")
    print(f"  {'link':<28} {'arm':<10} {'joint':<36} {'adds':>8}  geometry / chain from the root")
    for r in rows:
        arm = r["arm"] or (f"NONE<{r['below']}" if r["below"] else "none")
        chain = " > ".join(r["chain"]) if r["chain"] else ""
        adds = "" if r.get("added_mm") is None else f"{r['added_mm']:.2f} mm"
        print(
            f"  {r['link']:<28} {arm:<10} {r['joint'] or '(root)':<36} {adds:>8}  "
            f"{','.join(r['geometry'])}  {chain}"
        )
    print(_added_line(rows))
    left_out = [r["link"] for r in rows if r["below"]]
    if left_out:
        print(
            f"  NONE<ARM: {len(left_out)} collision link(s) that move with an arm and that "
            f"no arm claims: not checked"
        )
    if suggestion is not None:
        print(_arms_hint(args.robot, suggestion))
    if loaded is not None:
        listed = ", ".join(f"{p['pair']} {p['collider_pairs']:,}" for p in checked)
        total = sum(p["collider_pairs"] for p in checked)
        print(f"  checked: {total:,} collider pairs ({listed}); {loaded.n_joints} joints in q")
    if always is not None:
        print(_always_text(always, args.samples))
    return 0


def _links(args):
    """(rows, path, suggestion, robot): the collision-link rows (URDF: every collision
    link, with chain, joint and arm; others: the colliders), the file, the arms suggested
    for a URDF given without `--arms`, and the loaded robot (None where no arm is named,
    so no pair is checked)."""

    if not (str(args.robot).lower().endswith(".urdf") or args.robot.startswith("example:")):
        robot = _load(args)
        return [_collider_row(robot, c) for c in robot.colliders], robot.source, None, robot

    arms = parse_arms(args.arms)
    path = args.robot
    if args.robot.startswith("example:"):
        name = args.robot.split(":", 1)[1]
        path = example_urdf(name)
        arms = arms or EXAMPLE_ROBOTS[name].arms
    rows = [r._asdict() for r in survey_links(path, arms)]
    if not arms:
        return rows, path, suggest_arms(path), None
    try:
        return rows, path, None, _load(args)
    except RobotFileError as err:  # listed all the same; the pairs cannot be surveyed
        print(f"  (collider pairs not surveyed: {err})", file=sys.stderr)
        return rows, path, None, None


def _load(args):
    """The robot, without the load-time warning of always-colliding pairs where this
    command surveys them itself (`--samples` > 0): the pairs are printed once."""
    if not args.samples:
        return robot_from_args(args)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AlwaysCollidingWarning)
        return robot_from_args(args)


def _label_body(rows: list[dict], robot) -> None:
    """Rows of collision links in no arm that the loaded robot checks as its body group
    get the arm `BODY_GROUP`."""

    if robot is None or BODY_GROUP not in robot.arm_names:
        return
    body = {robot.links[c.link].name for c in robot.colliders if c.arm == BODY_GROUP}
    for r in rows:
        if r["arm"] is None and r["link"] in body:
            r["arm"], r["below"] = BODY_GROUP, None


def _label_added(rows: list[dict], robot) -> None:
    """Each row's `added_mm`: the most any of its link's colliders adds to the shape it
    contains (`Collider.added_m`), millimetres; None for links the robot did not load."""
    if robot is None:
        return
    worst: dict[str, float] = {}
    for c in robot.colliders:
        name = robot.links[c.link].name
        worst[name] = max(worst.get(name, 0.0), c.added_m)
    for r in rows:
        link = r["link"].split(": ", 1)[0]  # TOML rows: "link: collider"
        r["added_mm"] = round(1e3 * worst[link], 3) if link in worst else None


def _added_line(rows: list[dict]) -> str:
    """The line on the coarsest colliders: the largest `added_mm` and its link."""
    measured = [r for r in rows if r.get("added_mm") is not None]
    if not measured:
        return "  adds: not measured (no robot loaded)"
    top = max(measured, key=lambda r: r["added_mm"])
    return (
        f"  adds: the most a collider adds to its shape (a 'collision' verdict can have up "
        f"to both colliders' figures of true clearance): {top['added_mm']:.2f} mm, at "
        f"{top['link']}; --max-vertices N trades it against speed"
    )


def _checked_pairs(robot) -> list[dict]:
    """`[{"pair": "left-body", "collider_pairs": n}, ...]` of the loaded robot, in its
    pair order ([] without one)."""
    if robot is None:
        return []
    return [
        {"pair": f"{a}-{b}", "collider_pairs": len(robot.collider_pairs(a, b))}
        for a, b in robot.pairs
    ]


def _always_colliding(robot, samples: int):
    """`pair_survey.nearly_always_colliding` of the robot on `samples` states, or None
    (no robot loaded, or `--samples 0`)."""
    if robot is None or samples == 0:
        return None

    return nearly_always_colliding(robot, states=samples)


def _always_text(pairs, samples: int) -> str:
    """`dlgjk robot`'s lines on the pairs that collide in almost every state."""

    head = f"  collider pairs colliding in >= {ALWAYS_FRACTION:.0%} of {samples:,} sampled states:"
    if not pairs:
        return f"{head} none"
    lines = [head]
    lines += [
        f"    {p.link_a}: {p.collider_a}  ~  {p.link_b}: {p.collider_b}  {p.fraction:.1%}"
        for p in pairs
    ]
    lines.append(
        "  every state with them is 'collision'. If they can never touch on the real robot "
        "(meshes overlapping at a joint), disable them in an SRDF (--srdf FILE):"
    )
    lines += [f"    {line}" for line in srdf_lines(pairs)]
    return "\n".join(lines)


def _arms_hint(robot: str, suggestion) -> str:
    """`dlgjk robot`'s line for a URDF given without `--arms`."""
    head = "  no --arms: no link is in an arm, so no pair would be checked."
    if suggestion.branch is None:
        return f"{head} The tree does not branch into moving subtrees: give --arms NAME=PATTERN,..."
    return (
        f"{head} The tree branches at {suggestion.branch!r} into "
        f"{', '.join(suggestion.roots)}; try: dlgjk robot {shlex.quote(str(robot))} "
        f"--arms {shlex.quote(suggestion.option())}"
    )


def _collider_row(robot, collider) -> dict:
    """A `dlgjk robot` row for a collider of a loaded robot (TOML robots: D-H links)."""
    chain, k = [], collider.link
    while k >= 0:
        chain.append(robot.links[k].name)
        k = robot.links[k].parent
    link = robot.links[collider.link]
    joint = robot.joint_names[link.joint] if link.joint >= 0 else None
    return {
        "link": f"{link.name}: {collider.name}",
        "chain": list(reversed(chain)),
        "joint": joint,
        "geometry": ["hull"],
        "arm": collider.arm,
        "below": None,
    }
