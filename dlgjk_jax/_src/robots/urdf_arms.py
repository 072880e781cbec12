"""A URDF's links grouped into arms: the one rule of `arms={name: patterns}` (shell-style
patterns over link names, each link in one arm at most), and the collision links that
move with an arm but that no arm claims (a hand or an upper arm left out of `arms`),
which are reported, never silently dropped."""

from __future__ import annotations

import fnmatch
import warnings
from collections.abc import Mapping

from .types import RobotFileError


def arm_groups(path, link_names: list[str], arms, noun: str = "link") -> dict[str, str]:
    """{link: arm} from `arms` ({arm: pattern or patterns}); each link in one arm
    (`noun`: what the names are, for the messages: an MJCF's are bodies)."""
    if not arms:
        raise RobotFileError(f"{path}: arms: name at least one arm (a group of links)")
    group = {}
    for arm, patterns in arms.items():
        patterns = [patterns] if isinstance(patterns, str) else list(patterns)
        for pattern in patterns:
            matched = fnmatch.filter(link_names, pattern)
            if not matched:
                raise RobotFileError(f"{path}: arms[{arm!r}]: no {noun} matches {pattern!r}")
            for link in matched:
                if group.setdefault(link, arm) != arm:
                    raise RobotFileError(
                        f"{path}: {noun} {link!r} is in arms {group[link]!r} and {arm!r}"
                    )
    return group


class UnclaimedLinksWarning(UserWarning):
    """Collision links that move with one arm belong to no arm: they are not checked
    (a hand or an upper arm left out of `arms`, say)."""


def unclaimed_links(robot, group: Mapping[str, str]) -> dict[str, str]:
    """`{link: arm}` of the collision links that no arm claims but that move with one
    arm: below one of its links in the tree, or moved by a joint (the first movable one
    above the link) that moves that arm's links and no other arm's. In the file's link
    order.

    Args:
      robot: a yourdfpy `Robot` (the parsed URDF).
      group: `{link: arm}` of the claimed links.
    """
    by_child = {j.child: j for j in robot.joints}
    children = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j.child)
    arms_below = {}  # link -> arms of the claimed links in its subtree (itself included)

    def subtree_arms(link):
        if link not in arms_below:
            found = {group[link]} if link in group else set()
            for child in children.get(link, []):
                found |= subtree_arms(child)
            arms_below[link] = found
        return arms_below[link]

    for root in {k.name for k in robot.links} - set(by_child):
        subtree_arms(root)
    out = {}
    for link in robot.links:
        if link.name in group or not link.collisions:
            continue
        node, moved = link.name, False
        while node in by_child:  # up the chain: a claimed ancestor, or the arms below
            joint = by_child[node]  # the first movable joint that moves the link
            node = joint.parent
            if node in group:
                out[link.name] = group[node]
                break
            if joint.type != "fixed" and not moved:
                moved = True
                if len(arms_below[joint.child]) == 1:
                    out[link.name] = next(iter(arms_below[joint.child]))
                    break
    return out


def warn_unclaimed(path, robot, group) -> None:
    left_out = list(unclaimed_links(robot, group))
    if left_out:
        shown = ", ".join(left_out[:6])
        if len(left_out) > 6:
            shown += f" and {len(left_out) - 6} more"
        warnings.warn(
            f"{path}: {len(left_out)} collision link(s) that move with an arm belong to no "
            f"arm and are not checked: {shown} (add patterns to arms; list them with "
            f"`dlgjk robot`)",
            UnclaimedLinksWarning,
            stacklevel=3,
        )
