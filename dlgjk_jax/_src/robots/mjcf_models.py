"""MJCF robots by name: robosuite's robot models (`load_robot("robosuite:baxter")`),
two of one arm side by side (`"robosuite:two_panda"`), and MuJoCo Menagerie's models
(`"menagerie:aloha"`, `"menagerie:NAME/ENTRY"`).

Menagerie's models come through its own package (`mujoco-menagerie`): from its cache
(or a checkout named by `MENAGERIE_ROOT`), downloaded on first use where a network is
there; the robot alone (its default model) unless an entry point is named, since its
scenes add a floor plane.

robosuite ships its robots as MJCF files, meshes beside them
(`robosuite/models/assets/robots/NAME/robot.xml`). They are read where robosuite is
installed, without importing it (its import pulls in its simulation stack), and
compiled by MuJoCo (`mjcf_reader.robot_from_mjcf`). The two-armed ones have default
arms; any other takes `arms=`. `two_NAME` is a two-arm layout as robosuite's
"parallel" two-arm environments set one up: two copies of the arm `SEPARATION_M` apart
along y, facing +x, built with MuJoCo's own `MjSpec.attach` (names prefixed `left_`
and `right_`), written to a folder of this process and read from there.
"""

from __future__ import annotations

import atexit
import functools
import importlib.util
import pathlib
import re
import shutil
import tempfile

from .mjcf_reader import mjcf_robot
from .types import Robot, RobotFileError

ROBOSUITE_ARMS = {
    "baxter": {"left": "left_*", "right": "right_*"},
    "tiago": {"left": ["arm_left_*", "left_hand"], "right": ["arm_right_*", "right_hand"]},
}
"""Default arms (body-name patterns) of robosuite's two-armed robots."""
MENAGERIE_ARMS = {"aloha": {"left": "left/*", "right": "right/*"}}
"""Default arms of Menagerie's two-armed models."""
SEPARATION_M = 0.7
"""Distance between the two bases of a `two_NAME` layout, metres."""
_WRITTEN: dict[str, pathlib.Path] = {}
"""The file each source path or layout name (`two_NAME`) is read from, this process."""


def robosuite_folder() -> pathlib.Path:
    """robosuite's robot models folder.

    Raises:
      ImportError: robosuite is not installed (the message says how to get it).
    """
    spec = importlib.util.find_spec("robosuite")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("robosuite's robots need robosuite: pip install robosuite")
    return pathlib.Path(next(iter(spec.submodule_search_locations))) / "models/assets/robots"


def robosuite_mjcf(name: str) -> pathlib.Path:
    """The MJCF file of robosuite's robot `name` ("baxter", "panda", ...).

    Raises:
      KeyError: no such robot (the message lists robosuite's). ImportError: as
        `robosuite_folder`.
    """
    if name.startswith("two_"):
        return two_arm_layout(name.removeprefix("two_"))
    folder = robosuite_folder()
    path = folder / name / "robot.xml"
    if not path.is_file():
        known = sorted(p.parent.name for p in folder.glob("*/robot.xml"))
        raise KeyError(f"robosuite:{name}: no such robosuite robot; robots: {', '.join(known)}")
    return _compilable(path)


def _compilable(path: pathlib.Path) -> pathlib.Path:
    """`path`, or where MuJoCo refuses a mesh of too little volume for its inertia (a
    thin visual shell of robosuite 1.5.1's Baxter, which MuJoCo 4 compiles only as
    `inertia="shell"`, as robosuite 1.5.2 writes it), a copy with those meshes'
    inertia computed as shells, written once per process. Inertia is dynamics: no
    geometry changes, and any other error is MuJoCo's to report."""
    import mujoco

    key = str(path)
    if key not in _WRITTEN:
        _WRITTEN[key] = _shell_inertia(mujoco, path)
    return _WRITTEN[key]


def _shell_inertia(mujoco, path: pathlib.Path) -> pathlib.Path:
    """`_compilable`'s work, uncached."""
    spec, fixed = mujoco.MjSpec.from_file(str(path)), False
    for _ in range(len(spec.meshes)):
        try:
            spec.compile()
            break
        except ValueError as err:
            found = re.search(r"mesh volume is too small: (\S+)", str(err))
            if found is None:
                return path  # MuJoCo's own error, when the robot is loaded
            spec.mesh(found.group(1)).inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
            fixed = True
    if not fixed:
        return path
    _absolute_meshes(spec, path.parent)
    out = _folder() / f"{path.parent.name}.xml"
    out.write_text(spec.to_xml())
    return out


def _absolute_meshes(spec, folder: pathlib.Path) -> None:
    """Make `spec`'s mesh files absolute (read from `folder`), so its MJCF can be
    written and read anywhere."""
    for mesh in spec.meshes:
        if mesh.file and not pathlib.Path(mesh.file).is_absolute():
            mesh.file = str((folder / spec.meshdir / mesh.file).resolve())
    spec.meshdir = ""


@functools.cache
def _folder() -> pathlib.Path:
    """This process's folder of written MJCF files (removed at exit)."""
    folder = pathlib.Path(tempfile.mkdtemp(prefix="dlgjk-mjcf-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def robosuite_robot(name: str, **options) -> Robot:
    """robosuite's robot `name` as a `Robot` (`robot_from_mjcf`; `arms` defaults to
    `ROBOSUITE_ARMS[name]`, other options as `robot_from_mjcf` takes them).

    Raises:
      KeyError, ImportError: as `robosuite_mjcf`. RobotFileError: as `robot_from_mjcf`,
        or no arms given for a robot without default ones.
    """
    path = robosuite_mjcf(name)
    arms = {"left": "left_*", "right": "right_*"} if name.startswith("two_") else None
    if options.get("arms") is None and (arms or name in ROBOSUITE_ARMS):
        options = {**options, "arms": arms or ROBOSUITE_ARMS[name]}
    return mjcf_robot(path, options)


def two_arm_layout(arm: str) -> pathlib.Path:
    """The MJCF file of two of robosuite's `arm` side by side (module docstring),
    written once per process.

    Raises:
      KeyError, ImportError: as `robosuite_mjcf` for `arm`.
    """
    import mujoco

    key = f"two_{arm}"
    if key not in _WRITTEN:
        path = robosuite_mjcf(arm)
        spec = mujoco.MjSpec()
        spec.modelname = key
        for prefix, y in (("left_", SEPARATION_M / 2), ("right_", -SEPARATION_M / 2)):
            child = mujoco.MjSpec.from_file(str(path))
            _absolute_meshes(child, path.parent)  # before attaching: the child's folder
            frame = spec.worldbody.add_frame(pos=[0.0, y, 0.0])
            frame.attach_body(child.worldbody.first_body(), prefix, "")
        out = _folder() / f"{key}.xml"
        out.write_text(spec.to_xml())
        _WRITTEN[key] = out
    return _WRITTEN[key]


def menagerie_mjcf(name: str) -> pathlib.Path:
    """The MJCF file of Menagerie's model `NAME` (its default model) or `NAME/ENTRY`.

    Raises:
      ImportError: mujoco-menagerie is not installed. RobotFileError: an unknown model
        or entry point, or a model neither cached nor downloadable (Menagerie's
        message, naming it).
    """
    try:
        import mujoco_menagerie
    except ImportError as err:
        raise ImportError(
            f"menagerie:{name} needs mujoco-menagerie: pip install mujoco-menagerie (a "
            f"model is downloaded once; its cache or a MENAGERIE_ROOT checkout serves offline)"
        ) from err
    model, _, entry = name.partition("/")
    try:
        found = mujoco_menagerie.get(model)
        return found.xml(entry or found.default_model)
    except mujoco_menagerie.MenagerieError as err:
        raise RobotFileError(f"menagerie:{name}: {err}") from err


def menagerie_robot(name: str, **options) -> Robot:
    """Menagerie's model `name` as a `Robot` (`menagerie_mjcf`; `arms` defaults to
    `MENAGERIE_ARMS` for its two-armed models; other options as `robot_from_mjcf`)."""
    path = menagerie_mjcf(name)
    model = name.partition("/")[0]
    if options.get("arms") is None and model in MENAGERIE_ARMS:
        options = {**options, "arms": MENAGERIE_ARMS[model]}
    return mjcf_robot(path, options)
