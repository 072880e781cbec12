"""A URDF's collision links at a glance: where each hangs and which arm claims it.

`survey_links` answers the question a user has before choosing `arms`: which links
carry collision geometry, on which chain from the root, moved by which joint, and in
which arm a given set of patterns puts them (or none, flagged when the link moves with
an arm and is left out). `suggest_arms` proposes arms from the tree when none are
given: the moving subtrees below its first branching. No mesh is read.
"""

from __future__ import annotations

import fnmatch
import pathlib
from collections.abc import Mapping
from typing import NamedTuple

from .urdf_arms import arm_groups, unclaimed_links
from .urdf_tree import read_urdf


class LinkRow(NamedTuple):
    """One link with collision elements."""

    link: str
    """The link's name."""
    chain: tuple[str, ...]
    """Link names from the root to this link (both included)."""
    joint: str | None
    """`"NAME (TYPE)"` of the joint that carries the link, None for the root."""
    geometry: tuple[str, ...]
    """Kind of each collision element: box, cylinder, sphere or mesh."""
    arm: str | None
    """The arm whose patterns match the link, or None."""
    below: str | None
    """For an unclaimed link that moves with one arm (below one of its links, or moved
    by a joint of that arm alone): that arm. Such a link is not checked."""


def survey_links(path, arms: Mapping | None = None) -> list[LinkRow]:
    """Every link of a URDF that has collision elements, in the file's link order.

    Args:
      path: the `.urdf` file.
      arms: optional `{arm: pattern or patterns}` as `robot_from_urdf` takes them.

    Raises:
      RobotFileError: a missing or malformed file, or a pattern that matches no link.
    """
    path = pathlib.Path(path)
    robot = read_urdf(path).robot
    group = arm_groups(path, [k.name for k in robot.links], arms) if arms else {}
    by_child = {j.child: j for j in robot.joints}
    left_out = unclaimed_links(robot, group)
    rows = []
    for link in robot.links:
        if not link.collisions:
            continue
        chain = [link.name]
        while chain[-1] in by_child:
            chain.append(by_child[chain[-1]].parent)
        joint = by_child.get(link.name)
        below = left_out.get(link.name)
        rows.append(
            LinkRow(
                link.name,
                tuple(reversed(chain)),
                None if joint is None else f"{joint.name} ({joint.type})",
                tuple(_kind(c.geometry) for c in link.collisions),
                group.get(link.name),
                below,
            )
        )
    return rows


SEPARATORS = "_-./:"
"""Characters that end a name prefix (`left_`, `arm-1.`) in suggested arm patterns."""


class ArmSuggestion(NamedTuple):
    """Arms proposed from a URDF's kinematic tree (`suggest_arms`)."""

    branch: str | None
    """The link where the tree branches into its arms; None if it never does (one
    chain: no pair of arms)."""
    roots: tuple[str, ...]
    """The first link of each arm's subtree, in the file's joint order."""
    arms: dict[str, list[str]]
    """`{arm: patterns}`, one arm per subtree: `PREFIX*` patterns where the subtree's
    link names share prefixes that name no other link, else its collision links by
    name."""

    def option(self) -> str | None:
        """The `--arms` value (`head=head,l=l_*,r=r_*`), None without a branching."""
        if not self.arms:
            return None
        return ",".join(f"{arm}={','.join(patterns)}" for arm, patterns in self.arms.items())


def suggest_arms(path) -> ArmSuggestion:
    """Arms for a URDF given without any: the moving subtrees below the first
    branching of its trunk.

    From the root down, the trunk follows the child subtree that holds more than half
    of the movable (not fixed) joints below the link: past a mobile base's wheels and a
    humanoid's legs, through a torso. Where no child does, and two or more child
    subtrees move and hold collision links, each of those is proposed as an arm.

    Raises:
      RobotFileError: a missing or malformed file.
    """
    robot = read_urdf(pathlib.Path(path)).robot
    names = [k.name for k in robot.links]
    collides = {k.name for k in robot.links if k.collisions}
    children: dict[str, list] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)
    below = _subtrees(names, children)
    movable = {
        link: sum(j.type != "fixed" for k in below[link] for j in children.get(k, []))
        for link in names
    }

    def weight(joint) -> int:  # movable joints of the joint's subtree, itself included
        return (joint.type != "fixed") + movable[joint.child]

    link = next(n for n in names if n not in {j.child for j in robot.joints})
    while True:
        arms = [
            j
            for j in children.get(link, [])
            if weight(j) and any(k in collides for k in below[j.child])
        ]
        total = sum(weight(j) for j in children.get(link, []))
        trunk = [j for j in arms if 2 * weight(j) > total]
        if not trunk or len(arms) < 2 and not children.get(trunk[0].child):
            break
        link = trunk[0].child
    if len(arms) < 2:
        return ArmSuggestion(None, (), {})
    suggested: dict[str, list[str]] = {}
    for joint in arms:
        arm, patterns = _arm_patterns(joint.child, below[joint.child], names, collides)
        while arm in suggested:
            arm += "_"
        suggested[arm] = patterns
    return ArmSuggestion(link, tuple(j.child for j in arms), suggested)


def _subtrees(names: list[str], children: dict) -> dict[str, list[str]]:
    """{link: the links of its subtree, itself first}, for every link."""
    below: dict[str, list[str]] = {}
    for link in names:
        out, todo = [], [link]
        while todo:
            out.append(todo.pop())
            todo.extend(reversed([j.child for j in children.get(out[-1], [])]))
        below[link] = out
    return below


def _arm_patterns(root: str, links: list[str], names: list[str], collides: set) -> tuple:
    """(arm name, patterns) that claim links of the subtree `links` below `root` and
    no other link: for each collision link its shortest `PREFIX*` (cut after a
    separator or before a capital: `left_`, `LShoulder`) that matches subtree links
    only, else its own name. The arm is named after the first pattern's prefix."""
    inside = set(links)
    patterns: list[str] = []
    for link in (k for k in links if k in collides):
        if any(fnmatch.fnmatchcase(link, p) for p in patterns):
            continue
        patterns.append(
            next(
                (
                    link[:i] + "*"
                    for i in _cuts(link)
                    if set(fnmatch.filter(names, link[:i] + "*")) <= inside
                ),
                link,
            )
        )
    arm = patterns[0][:-1].strip(SEPARATORS) if patterns and patterns[0].endswith("*") else ""
    return arm or root, patterns


def _cuts(name: str) -> list[int]:
    """Where a prefix of `name`, two characters or more, may end: after a separator,
    before a capital letter that follows a small letter or a digit (`Left|Shoulder`),
    before digits (`LFinger|11`)."""
    return [
        i
        for i in range(2, len(name))
        if name[i - 1] in SEPARATORS
        or (name[i].isupper() and (name[i - 1].islower() or name[i - 1].isdigit()))
        or (name[i].isdigit() and name[i - 1].isalpha())
    ]


def _kind(geometry) -> str:
    for kind in ("box", "cylinder", "sphere", "mesh"):
        if getattr(geometry, kind, None) is not None:
            return kind
    return "none"
