"""A URDF file read strictly: well-formed XML, parsed by yourdfpy without meshes, and
its links and joints checked to form one tree (as urdfdom requires), which everything
that walks it relies on."""

from __future__ import annotations

import pathlib

from .types import RobotFileError


def read_urdf(path: pathlib.Path):
    """The yourdfpy model of a URDF file, after a strict XML check."""
    import yourdfpy
    from lxml import etree

    if not path.is_file():
        raise RobotFileError(f"{path}: no such URDF file")
    try:  # strict first: yourdfpy recovers from broken XML, and a truncated file
        etree.parse(str(path))  # would silently lose its colliders
    except etree.XMLSyntaxError as err:
        raise RobotFileError(f"{path}: not well-formed XML: {err}") from err
    try:
        model = yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as err:  # lxml and yourdfpy raise many kinds
        raise RobotFileError(f"{path}: not a readable URDF: {err}") from err
    check_tree(model.robot, path)
    return model


def check_tree(robot, path: pathlib.Path) -> None:
    """A URDF's links and joints must form one tree (as urdfdom requires): unique link
    and joint names, joints between existing links, one parent joint per link, one
    root, and no cycle. Everything that walks the tree relies on it.

    Raises:
      RobotFileError: naming the file and the offending link or joint.
    """
    for kind, names in (
        ("link", [k.name for k in robot.links]),
        ("joint", [j.name for j in robot.joints]),
    ):
        seen = set()
        for n in names:
            if n in seen:
                raise RobotFileError(f"{path}: {kind} name {n!r} is used twice")
            seen.add(n)
    links = {k.name for k in robot.links}
    parent_joint = {}
    for j in robot.joints:
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                raise RobotFileError(
                    f"{path}: joint {j.name!r}: {role} link {link!r} does not exist"
                )
        if j.child in parent_joint:
            raise RobotFileError(
                f"{path}: link {j.child!r} has two parent joints, {parent_joint[j.child]!r} and "
                f"{j.name!r}: a URDF is a tree"
            )
        parent_joint[j.child] = j.name
    roots = [k.name for k in robot.links if k.name not in parent_joint]
    if len(roots) > 1:
        raise RobotFileError(
            f"{path}: {len(roots)} root links {roots[:6]}: a URDF has one root "
            f"(join them with fixed joints)"
        )
    children = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j.child)
    reached, todo = set(roots), list(roots)
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in reached:
                reached.add(child)
                todo.append(child)
    if len(reached) != len(links):
        loop = sorted(parent_joint[n] for n in links - reached)
        raise RobotFileError(f"{path}: the joints {loop[:6]} form a cycle: a URDF is a tree")
