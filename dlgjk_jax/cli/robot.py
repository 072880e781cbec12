"""`dlgjk robot`: a robot's collision links, their chain from the root, joint and arm, and
arm patterns suggested from the kinematic tree."""

from __future__ import annotations

import json
import shlex

from .options import robot_from_args


def add_parser(sub, parents) -> None:
    """`dlgjk robot` and its flags (`parents()`: fresh parent parsers)."""
    p = sub.add_parser(
        "robot",
        parents=parents(),
        help="list a robot's collision links: chain from the root, joint, arm",
    )
    p.add_argument("file", nargs="?", help="a .urdf file (same as --robot FILE)")
    p.set_defaults(func=run)


def run(args) -> int:
    """List a robot's collision links (URDF: every one, with chain, joint and arm; and
    without `--arms`, arms suggested from the kinematic tree)."""
    from ..robots.link_survey import suggest_arms, survey_links

    if args.file:
        if args.robot != "four_arm":
            raise ValueError(f"give the robot once: {args.file} or --robot {args.robot}")
        args.robot = args.file
    if str(args.robot).lower().endswith(".urdf") or args.robot.startswith("example:"):
        from .options import parse_arms

        arms = parse_arms(args.arms)
        path = args.robot
        if args.robot.startswith("example:"):
            from ..robots.examples import EXAMPLE_ROBOTS, example_urdf

            name = args.robot.split(":", 1)[1]
            path = example_urdf(name)
            arms = arms or EXAMPLE_ROBOTS[name].arms
        rows = [r._asdict() for r in survey_links(path, arms)]
        suggestion = None if arms else suggest_arms(path)
    else:
        robot = robot_from_args(args)
        rows = [_collider_row(robot, c) for c in robot.colliders]
        path, suggestion = robot.source, None
    if args.json:
        out = {"robot": str(path), "links": rows}
        if suggestion is not None:
            out["suggested_arms"] = suggestion.option()
        print(json.dumps(out, indent=2))
        return 0
    kind = "collider(s)" if rows and rows[0]["geometry"] == ["hull"] else "collision link(s)"
    print(f"{path}: {len(rows)} {kind}")
    print(f"  {'link':<28} {'arm':<10} {'joint':<36} geometry / chain from the root")
    for r in rows:
        arm = r["arm"] or (f"NONE<{r['below']}" if r["below"] else "none")
        chain = " > ".join(r["chain"]) if r["chain"] else ""
        print(
            f"  {r['link']:<28} {arm:<10} {r['joint'] or '(root)':<36} "
            f"{','.join(r['geometry'])}  {chain}"
        )
    left_out = [r["link"] for r in rows if r["below"]]
    if left_out:
        print(
            f"  NONE<ARM: {len(left_out)} collision link(s) that move with an arm and that "
            f"no arm claims: not checked"
        )
    if suggestion is not None:
        print(_arms_hint(args.robot, suggestion))
    return 0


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
