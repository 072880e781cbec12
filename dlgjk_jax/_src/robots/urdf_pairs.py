"""Which group pairs of a URDF robot are checked: the whole robot (the links outside
every arm as `BODY_GROUP`, each group against the others and itself, MoveIt's
semantics), arm against arm only (`"arms"`), or a requested list; and the link pairs an
SRDF disables. Which collider pairs each group pair holds is `Robot.collider_pairs`."""

from __future__ import annotations

import itertools
import pathlib
from typing import cast

from .types import BODY_GROUP, OTHER_GROUPS, Robot, RobotFileError, pair_problem


def completed_pairs(path, robot: Robot, pairs, self_collision: bool, generated: bool):
    """`pairs` with each group against itself added (`self_collision`, where it has
    collider pairs), the `generated` (whole-robot default) pairs with nothing to check
    left out, and every pair left holding a collider pair.

    Raises:
      RobotFileError: a requested pair with nothing to check, or no pair at all.
    """
    if self_collision:
        pairs = pairs + [(a, a) for a in robot.arm_names if robot.collider_pairs(a, a)]
    if generated:
        pairs = [(a, b) for a, b in pairs if robot.collider_pairs(a, b)]
    for a, b in pairs:
        if not robot.collider_pairs(a, b):
            raise RobotFileError(
                f"{path}: arm pair {a}-{b}: every collider pair is disabled or joins links "
                f"that cannot move apart"
            )
    if not pairs:
        raise RobotFileError(
            f"{path}: arms: {list(robot.arm_names)} make no pair to check (name two arms or "
            f"more, or set self_collision)"
        )
    return pairs


def whole_robot(path, arms, pairs) -> bool:
    """Whether `robot_from_urdf` builds the body group: for the whole robot (`pairs`
    None) or a pair list that names it; and the arm names must leave it free."""
    for group in OTHER_GROUPS:
        if group in arms:
            raise RobotFileError(
                f"{path}: arms: {group!r} is taken (the links outside every arm, a scene's "
                f"obstacles, attached objects); call the arm something else"
            )
    if isinstance(pairs, str):
        if pairs != "arms":
            raise RobotFileError(
                f"{path}: pairs: {pairs!r}: give 'arms', a list of pairs, or None (the whole robot)"
            )
        return False
    return pairs is None or any(BODY_GROUP in tuple(p) for p in pairs)


def requested_pairs(path, arm_names, colliders, pairs) -> list[tuple[str, str]]:
    """The arm pairs asked for (default: every pair of different groups of
    `arm_names`, in its order), each checked by the one pair rule
    (`types.pair_problem`)."""
    if pairs is None:
        pairs = list(itertools.combinations(arm_names, 2))
    pairs = [cast(tuple[str, str], tuple(p)) for p in pairs]
    for p in pairs:
        problem = pair_problem(p, arm_names, colliders)
        if problem:
            raise RobotFileError(f"{path}: pairs: {p!r}: {problem}")
    return pairs


def read_srdf_disabled(srdf, links: set[str] | None = None) -> frozenset:
    """`frozenset({link1, link2})` of every `<disable_collisions>` of an SRDF file.

    Raises:
      RobotFileError: missing or not well-formed file, an element without link1/link2,
        or (given `links`) a link name the URDF does not have.
    """
    from lxml import etree

    srdf = pathlib.Path(srdf)
    if not srdf.is_file():
        raise RobotFileError(f"{srdf}: no such SRDF file")
    try:
        root = etree.parse(str(srdf)).getroot()
    except etree.XMLSyntaxError as err:
        raise RobotFileError(f"{srdf}: not well-formed XML: {err}") from err
    out = set()
    for k, element in enumerate(root.iter("disable_collisions")):
        a, b = element.get("link1"), element.get("link2")
        if not a or not b:
            raise RobotFileError(f"{srdf}: disable_collisions[{k}] needs link1 and link2")
        for n in (a, b):
            if links is not None and n not in links:
                raise RobotFileError(f"{srdf}: disable_collisions[{k}]: no link {n!r} in the URDF")
        out.add(frozenset((a, b)))
    return frozenset(out)
