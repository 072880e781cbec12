"""A URDF's collision links at a glance: where each hangs and which arm claims it.

`survey_links` answers the question a user has before choosing `arms`: which links
carry collision geometry, on which chain from the root, moved by which joint, and in
which arm a given set of patterns puts them (or none, flagged when the link moves with
an arm and is left out). No mesh is read.
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping
from typing import NamedTuple

from .urdf_reader import _arm_groups, _read, unclaimed_links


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
    robot = _read(path).robot
    group = _arm_groups(path, [k.name for k in robot.links], arms) if arms else {}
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


def _kind(geometry) -> str:
    for kind in ("box", "cylinder", "sphere", "mesh"):
        if getattr(geometry, kind, None) is not None:
            return kind
    return "none"
