"""Every input a user has, mutated by hypothesis: robot TOML, URDF (and its meshes),
SRDF, model files, dataset files, path CSV and ROS trajectory files and CLI arguments.

The judge is the same for all: a mutated input either loads into something sound
(finite, bounded, the same content where a checksum promises it) or is refused with
the package's own error type, whose message names the file; never another exception
(a TypeError, a KeyError, a LinAlgError deep in the code). Path verdicts on what loads
are judged by coal in float64, and a CLI refusal is one line with exit code 2 that
leaves no file behind.
"""

import json
import pathlib
import re
import tomllib
import zipfile

import flax.serialization
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dlgjk_jax
from dlgjk_jax._src.checking.path_files import read_path_csv
from dlgjk_jax._src.geometry import hull
from dlgjk_jax._src.learning.dataset import DatasetError, load_dataset
from dlgjk_jax._src.learning.model_file import ModelError, load_model, model_path
from dlgjk_jax._src.robots.toml_reader import robot_from_dict
from dlgjk_jax._src.robots.types import RobotFileError

from .helpers import MOVEIT_SCENE, run_cli
from .robot_files import ARMS, MJCF_ARMS, MJCF_TWIN, SHIPPED, SRDF, TWO_ARMS

pytest.importorskip("yourdfpy")

FUZZ = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,  # the same examples on every run: CI never flakes on a new one
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
HOSTILE_NUMBERS = ["nan", "inf", "-inf", "1e30", "-1e30", "1e400", "0", "-0.5", "1e-30", "", "x"]
"""Replacements for a number in a file: non-finite, huge, zero, negative, empty, text."""
HOSTILE_VALUES = [
    float("nan"), float("inf"), -float("inf"), 1e30, -1e30, 0, -1, 0.0, 1e-30, True, "x", "",
    [], [1, 2], {}, {"a": 1}, [[1, 2, 3]],
]  # fmt: skip
"""Replacements for a TOML value: every TOML type, with hostile numbers."""


def _refused(err: Exception, path) -> bool:
    """The package's refusal: its own error types, the file named in the message."""
    assert isinstance(err, (RobotFileError, ModelError, DatasetError, ValueError)), repr(err)
    assert pathlib.Path(path).name in str(err), f"the message does not name the file: {err}"
    return True


def _assert_sound_robot(robot) -> None:
    """What every loaded robot must be: finite, bounded colliders with volume, and
    limits and link frames the checkers can use."""
    assert robot.pairs, "a robot with nothing to check"
    for c in robot.colliders:
        assert c.points.ndim == 2 and c.points.shape[1] == 3
        assert 4 <= len(c.points) <= hull.MAX_VERTICES
        assert np.all(np.isfinite(c.points)) and np.abs(c.points).max() <= hull.MAX_LENGTH_M
        hull.check_solid(c.points)
    for link in robot.links:
        assert np.all(np.isfinite(link.origin)) and np.all(np.isfinite(link.axis))
        assert np.isfinite(link.scale) and np.isfinite(link.offset)
    lower, upper = robot.sample_range
    assert np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower <= upper)


# --- text mutations shared by the file formats -------------------------------------


@st.composite
def text_mutation(draw, text: str) -> str:
    """One hostile edit of a text file: a number replaced, an attribute or a line
    deleted, a line duplicated, the file truncated, or one byte flipped."""
    kind = draw(st.sampled_from(["number", "attribute", "line", "duplicate", "truncate", "flip"]))
    if kind == "number":
        spots = [m.span() for m in re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?", text)]
        a, b = draw(st.sampled_from(spots))
        return text[:a] + draw(st.sampled_from(HOSTILE_NUMBERS)) + text[b:]
    if kind == "attribute":
        spots = [m.span() for m in re.finditer(r'\s[\w:]+="[^"]*"', text)] or [(0, 0)]
        a, b = draw(st.sampled_from(spots))
        return text[:a] + text[b:]
    lines = text.splitlines(keepends=True)
    i = draw(st.integers(0, len(lines) - 1))
    if kind == "line":
        return "".join(lines[:i] + lines[i + 1 :])
    if kind == "duplicate":
        return "".join(lines[: i + 1] + lines[i:])
    if kind == "truncate":
        return text[: draw(st.integers(0, len(text) - 1))]
    data = bytearray(text.encode())
    k = draw(st.integers(0, len(data) - 1))
    data[k] ^= 1 << draw(st.integers(0, 7))
    return data.decode("utf-8", errors="replace")


# --- robot files ---------------------------------------------------------------------


@FUZZ
@given(data=st.data())
def test_mutated_urdf_loads_soundly_or_is_refused_naming_the_file(tmp_path, data):
    text = data.draw(text_mutation(TWO_ARMS))
    path = tmp_path / "mutant.urdf"
    path.write_text(text)
    try:
        robot = dlgjk_jax.load_robot(path, arms=ARMS)
    except Exception as err:
        assert _refused(err, path)
        return
    _assert_sound_robot(robot)


@FUZZ
@given(data=st.data())
def test_mutated_mjcf_loads_soundly_or_is_refused_never_dropping_a_geom(tmp_path, data):
    mujoco = pytest.importorskip("mujoco")
    from dlgjk_jax._src.mujoco_judge import mujoco_tested_pairs

    text = data.draw(text_mutation(MJCF_TWIN))
    path = tmp_path / "mutant.xml"
    path.write_text(text)
    try:
        robot = dlgjk_jax.load_robot(path, arms=MJCF_ARMS)
    except Exception as err:
        assert _refused(err, path) and "\n" not in str(err)
        return
    _assert_sound_robot(robot)
    model = mujoco.MjModel.from_xml_path(str(path))  # MuJoCo's own word on what collides
    ours = {c.name.split("#")[0] for c in robot.colliders}
    for g in {g for pair in mujoco_tested_pairs(model) for g in pair}:
        body = model.body(model.geom_bodyid[g]).name
        name = model.geom(g).name or f"{body}/geom{g - model.body(body).geomadr[0]}"
        assert name in ours, f"geom {name!r}, which MuJoCo collides, is not checked"


@FUZZ
@given(data=st.data())
def test_mutated_srdf_loads_soundly_or_is_refused_naming_the_file(tmp_path, data, twin):
    path = tmp_path / "mutant.srdf"
    path.write_text(data.draw(text_mutation(SRDF)))
    try:
        robot = dlgjk_jax.load_robot(twin, arms=ARMS, srdf=path)
    except Exception as err:
        assert _refused(err, path)
        return
    _assert_sound_robot(robot)


TWIN_SCENE = """\
base_pose: {xyz: [0, 0, 0.01], rpy: [0, 0, 0.2]}
objects:
  - {name: table, box: [0.6, 0.6, 0.04], pose: {xyz: [0.4, 0, 0.2], rpy: [0, 0.1, 0]}}
  - {name: post, cylinder: [0.03, 0.5], pose: {xyz: [0.3, 0.3, 0.25], quat: [0, 0, 0, 1]}}
  - {name: ball, sphere: 0.05, frame: base, pose: {xyz: [0.1, -0.3, 0.6]}}
attached:
  - {name: tool, capsule: [0.02, 0.1], link: l_hand, pose: {xyz: [0.05, 0, 0]},
     touch_links: [l_fore]}
"""


@FUZZ
@given(data=st.data())
@pytest.mark.parametrize("name, text", [("s.yaml", TWIN_SCENE), ("s.scene", MOVEIT_SCENE)])
def test_mutated_scene_files_load_soundly_or_are_refused_naming_the_file(
    tmp_path, data, twin, name, text
):
    path = tmp_path / name
    path.write_text(data.draw(text_mutation(text)))
    try:
        robot = dlgjk_jax.load_robot(twin, arms=ARMS, scene=path)
    except Exception as err:
        assert _refused(err, path)
        return
    _assert_sound_robot(robot)


def _leaves(tree, prefix=()):
    """Every (key path, value) of a parsed TOML document."""
    items = tree.items() if isinstance(tree, dict) else enumerate(tree)
    for k, v in items:
        if isinstance(v, (dict, list)) and v:
            yield prefix + (k,), v
            yield from _leaves(v, prefix + (k,))
        else:
            yield prefix + (k,), v


@st.composite
def toml_mutation(draw, doc: dict) -> dict:
    """A deep copy of `doc` with one value replaced by a hostile one, or deleted."""
    doc = json.loads(json.dumps(doc))
    paths = [p for p, _ in _leaves(doc)]
    path = draw(st.sampled_from(paths))
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    if draw(st.booleans()):
        parent[path[-1]] = draw(st.sampled_from(HOSTILE_VALUES))
    elif isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent.pop(path[-1])
    return doc


SHIPPED_DOC = tomllib.loads(SHIPPED.read_text())


@FUZZ
@given(doc=toml_mutation(SHIPPED_DOC))
def test_mutated_toml_loads_soundly_or_is_refused_naming_the_field(doc):
    try:
        robot = robot_from_dict(doc, source="mutant.toml")
    except Exception as err:
        assert _refused(err, "mutant.toml")
        return
    _assert_sound_robot(robot)
    assert np.all(np.isfinite(robot.step)) and np.all(robot.step >= 0)


@FUZZ
@given(data=st.data())
def test_damaged_toml_text_is_refused_naming_the_file(tmp_path, data):
    path = tmp_path / "mutant.toml"
    path.write_text(data.draw(text_mutation(SHIPPED.read_text())))
    try:
        robot = dlgjk_jax.load_robot(path)
    except Exception as err:
        assert _refused(err, path)
        return
    _assert_sound_robot(robot)


MESHES = {
    "empty": "",
    "two points": "v 0 0 0\nv 1 0 0\n",
    "flat": "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 3 4\n",
    "nan vertex": "v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 0 1\nv 1 1 1\nf 1 2 3\nf 1 2 4\nf 3 4 5\n",
    "inf vertex": "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 inf\nf 1 2 3\nf 1 2 4\n",
    "huge": "v 0 0 0\nv 1e9 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n",
    "non-manifold": "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 2 2 2\nf 1 2 3\nf 1 2 4\nf 1 2 5\n",
    "face index out of range": "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 9\n",
    "garbage": "\x00\x01binary garbage\xff",
}


@pytest.mark.parametrize("mesh", sorted(MESHES))
@pytest.mark.parametrize("scale", ["0.05 0.05 0.05", "0 0 0", "nan 1 1", "1 1"])
def test_hostile_meshes_load_soundly_or_are_refused_naming_file_and_link(tmp_path, mesh, scale):
    (tmp_path / "m.obj").write_text(MESHES[mesh])
    path = tmp_path / "meshy.urdf"
    path.write_text(
        TWO_ARMS.replace('<sphere radius="0.05"/>', f'<mesh filename="m.obj" scale="{scale}"/>')
    )
    try:
        robot = dlgjk_jax.load_robot(path, arms=ARMS)
    except Exception as err:
        assert _refused(err, path) and "l_hand" in str(err), err
        return
    assert mesh in ("non-manifold",) and scale == "0.05 0.05 0.05", "a bad mesh loaded"
    _assert_sound_robot(robot)


@pytest.mark.parametrize(
    "uri", ["package://nowhere/m.obj", "package:///nowhere/m.obj", "file:///nonexistent/m.obj",
            "missing.stl", ""]
)  # fmt: skip
def test_missing_and_unresolved_meshes_are_refused_naming_file_and_link(tmp_path, uri):
    path = tmp_path / "meshy.urdf"
    path.write_text(TWO_ARMS.replace('<sphere radius="0.05"/>', f'<mesh filename="{uri}"/>'))
    with pytest.raises(RobotFileError, match=r"meshy\.urdf: link 'l_hand' collision\[0\]"):
        dlgjk_jax.load_robot(path, arms=ARMS)


@pytest.mark.slow
def test_a_million_triangle_mesh_becomes_a_bounded_containing_hull(tmp_path):
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=8, radius=0.05)  # 1.3 M faces
    sphere = trimesh.Trimesh(sphere.vertices, sphere.faces[:1_000_000], process=False)
    sphere.export(tmp_path / "big.stl")
    path = tmp_path / "big.urdf"
    path.write_text(TWO_ARMS.replace('<sphere radius="0.05"/>', '<mesh filename="big.stl"/>'))
    robot = dlgjk_jax.load_robot(path, arms=ARMS)
    _assert_sound_robot(robot)
    hand = next(c for c in robot.colliders if c.name == "l_hand/collision[0]")
    written = trimesh.load(tmp_path / "big.stl", force="mesh", process=False)  # float32
    inside = _inside_hull(np.asarray(written.vertices, np.float64), hand.points)
    assert inside.all(), "the collider does not contain the mesh"


def _inside_hull(points, vertices, tol=1e-9):
    from scipy.spatial import ConvexHull

    eq = ConvexHull(vertices).equations
    normals = np.ascontiguousarray(eq[:, :3].T)  # a strided slice would skip BLAS (10x slower)
    rows = range(0, len(points), 65_536)  # small temporaries: fresh pages are slow to fault in
    return np.concatenate(
        [np.all(points[i : i + 65_536] @ normals <= tol - eq[:, 3], 1) for i in rows]
    )


def test_a_hundred_thousand_point_toml_collider_is_bounded(tmp_path):
    """A huge TOML collider becomes a containing polytope of at most MAX_VERTICES
    vertices (else every collider is padded to its size and memory explodes)."""
    rng = np.random.default_rng(0)
    cloud = np.round(rng.normal(size=(100_000, 3)) * 50 + [-350, 0, 0], 4)  # mm, as written
    text = SHIPPED.read_text()
    start = text.index("points = [")
    end = text.index("\n]\n", start) + 3
    rows = ",\n".join(f"[{x:.4f}, {y:.4f}, {z:.4f}]" for x, y, z in cloud)
    path = tmp_path / "big.toml"
    path.write_text(text[:start] + f"points = [\n{rows}\n]\n" + text[end:])
    robot = dlgjk_jax.load_robot(path)
    _assert_sound_robot(robot)
    first = robot.colliders[0]
    assert len(first.points) <= hull.MAX_VERTICES
    assert _inside_hull(cloud * 1e-3, first.points).all()


# --- model and dataset files ------------------------------------------------------------


@st.composite
def damaged(draw, raw: bytes) -> bytes:
    """`raw` truncated at a random offset, or with one random bit flipped."""
    if draw(st.booleans()):
        return raw[: draw(st.integers(0, len(raw) - 1))]
    out = bytearray(raw)
    out[draw(st.integers(0, len(out) - 1))] ^= 1 << draw(st.integers(0, 7))
    return bytes(out)


@pytest.fixture(scope="module")
def model_bytes(robot):
    return model_path(robot, ("LF", "RF")).read_bytes()


@FUZZ
@given(data=st.data())
def test_damaged_model_files_are_refused(tmp_path, data, robot, model_bytes):
    """A truncated file or one flipped bit anywhere: refused (msgpack, format or the
    checksum over parameters and metadata)."""
    path = tmp_path / "damaged.dlnet"
    path.write_bytes(data.draw(damaged(model_bytes)))
    with pytest.raises(ModelError, match="damaged.dlnet"):
        load_model(path, robot, ("LF", "RF"))


def _rewritten_model(tmp_path, model_bytes, edit) -> pathlib.Path:
    """A model file with its document edited by `edit(doc, meta)` and a valid checksum:
    what another writer, an older or newer package, or a careful forger produces."""
    from dlgjk_jax._src.learning.model_file import _digest

    doc = flax.serialization.msgpack_restore(model_bytes)
    meta = json.loads(doc["metadata"])
    edit(doc, meta)
    doc["metadata"] = json.dumps(meta, sort_keys=True)
    doc["sha256"] = _digest(doc["params"], doc["metadata"])
    path = tmp_path / "edited.dlnet"
    path.write_bytes(flax.serialization.msgpack_serialize(doc))
    return path


def _drop(key):
    return lambda doc, meta: meta.pop(key)


EDITS = {
    "another robot": (lambda doc, meta: meta.update(robot_fingerprint="0" * 64), "trained for"),
    "another pair": (lambda doc, meta: meta.update(pair="RF-RS"), "pair RF-RS"),
    "newer format": (lambda doc, meta: doc.update(format_version=2), "newer"),
    "another format": (lambda doc, meta: doc.update(format="x"), "not a dlgjk-dlnet"),
    "no threshold": (_drop("threshold"), "metadata.threshold"),
    "no fingerprint": (_drop("robot_fingerprint"), "metadata.robot_fingerprint"),
    "no margin": (_drop("margin_m"), "metadata.margin_m"),
    "no normaliser": (_drop("normaliser"), "metadata.normaliser"),
    "unknown mode": (lambda doc, meta: meta.update(mode="magic"), "metadata.mode"),
    "bad layers": (lambda doc, meta: meta.update(hidden=[12, "x"]), "metadata.hidden"),
    "other topology": (lambda doc, meta: meta.update(hidden=[12, 24]), "topology"),
}


@pytest.mark.parametrize("edit", sorted(EDITS))
def test_model_files_of_another_robot_pair_version_or_schema_are_refused(
    tmp_path, robot, model_bytes, edit
):
    change, message = EDITS[edit]
    path = _rewritten_model(tmp_path, model_bytes, change)
    with pytest.raises(ModelError, match="edited.dlnet") as err:
        load_model(path, robot, ("LF", "RF"))
    assert message in str(err.value)
    rc, _, out = run_cli(["verify", "--model", str(path), "--samples", "0", "--no-progress"])
    assert rc == 2 and out.count("\n") == 1 and "edited.dlnet" in out, out


@FUZZ
@given(data=st.data())
def test_damaged_dataset_files_are_refused_or_load_the_same_content(tmp_path, data, coarse_data):
    """A truncated or bit-flipped .npz: refused, or (a flip in a zip field nothing
    reads, such as a timestamp) loads the very same arrays and metadata."""
    path = tmp_path / "damaged.npz"
    path.write_bytes(data.draw(damaged(coarse_data.path.read_bytes())))
    try:
        got = load_dataset(path)
    except Exception as err:
        assert isinstance(err, DatasetError) and _refused(err, path)
        return
    np.testing.assert_array_equal(got.distance, coarse_data.distance)
    np.testing.assert_array_equal(got.collision, coarse_data.collision)
    assert got.metadata == coarse_data.metadata


def test_datasets_with_edited_arrays_or_of_another_robot_are_refused(tmp_path, coarse_data, robot):
    with np.load(coarse_data.path) as f:
        arrays = {k: f[k] for k in f.files}
    collision = arrays["collision"].copy()
    collision.flat[0] = ~collision.flat[0]
    np.savez(tmp_path / "edited.npz", **{**arrays, "collision": collision})
    with pytest.raises(DatasetError, match=r"edited\.npz: checksum of 'collision'"):
        load_dataset(tmp_path / "edited.npz")
    with pytest.raises(DatasetError, match="fingerprint"):
        load_dataset(coarse_data.path, robot)  # built for the coarse robot
    with zipfile.ZipFile(tmp_path / "nometa.npz", "w") as z:
        z.writestr("distance.npy", b"")
    with pytest.raises(DatasetError, match=r"nometa\.npz"):
        load_dataset(tmp_path / "nometa.npz")


# --- path CSV files ---------------------------------------------------------------------

CELLS = st.one_of(
    st.floats(-4, 4).map(lambda v: f"{v:.6g}"),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "", "abc", " 0.1 ", "0x10", "1,5"]),
)


@st.composite
def path_csv(draw, robot):
    """A path file with hostile edits: a joint column missing, renamed or extra;
    hostile cells; short rows; blank lines; a BOM or UTF-16; a unit flag."""
    names = list(robot.joint_names)
    header = draw(st.permutations(names))
    edit = draw(st.sampled_from(["none", "drop", "rename", "extra", "duplicate"]))
    if edit == "drop":
        header = header[1:]
    elif edit == "rename":
        header = [h + "_x" if i == 0 else h for i, h in enumerate(header)]
    elif edit == "extra":
        header = [*header, "time"]
    elif edit == "duplicate":
        header = [*header, header[0]]
    mid = (robot.sample_range[0] + robot.sample_range[1]) / 2
    rows = []
    for _ in range(draw(st.integers(0, 4))):
        row = [f"{mid[names.index(h)]:.6g}" if h in names else "0" for h in header]
        if draw(st.booleans()):
            row[draw(st.integers(0, len(row) - 1))] = draw(CELLS)
        if draw(st.integers(0, 9)) == 0:
            row = row[:-1]
        rows.append(",".join(row))
    text = "\n".join([",".join(header), *rows]) + "\n" * draw(st.integers(0, 3))
    encoding = draw(st.sampled_from(["utf-8", "utf-8-sig", "utf-16", "latin-1"]))
    motor = draw(st.booleans())
    return text.encode(encoding, errors="replace"), motor


@settings(FUZZ, max_examples=40)
@given(data=st.data())
def test_hostile_path_csv_files_are_refused_or_checked_soundly(tmp_path, data, robot):
    """`dlgjk check` on a hostile path file: exit 2 with one line naming the file, or
    verdicts of which none is "free" where coal (float64, our hulls) finds contact."""
    from dlgjk_jax.judges import coal_pair_distances

    raw, motor = data.draw(path_csv(robot))
    path = tmp_path / "hostile.csv"
    path.write_bytes(raw)
    on_invalid = data.draw(st.sampled_from(["raise", "collision"]))
    args = ["check", str(path), "--json", "--no-progress", "--on-invalid", on_invalid]
    rc, out, err = run_cli(args + (["--motor-units"] if motor else []))
    if rc == 2:
        assert err.count("\n") == 1 and "hostile.csv" in err, err
        return
    assert rc in (0, 3), err
    q = read_path_csv(robot, path, motor_units=motor)
    collision = np.array(json.loads(out)["collision"], bool)
    for state, free in zip(q, ~collision, strict=True):
        if free:
            assert np.all(np.isfinite(state))
            assert coal_pair_distances(robot, state).min() > 0, state


def test_utf16_bom_and_trailing_blank_lines_read_like_plain_utf8(tmp_path, robot):
    names = robot.joint_names
    mid = (robot.sample_range[0] + robot.sample_range[1]) / 2
    text = ",".join(names) + "\n" + ",".join(f"{v:.9g}" for v in mid) + "\n\n\n"
    want = None
    for encoding in ("utf-8", "utf-8-sig", "utf-16", "utf-16-be"):
        data = text.encode(encoding)
        if encoding == "utf-16-be":
            data = b"\xfe\xff" + data
        (tmp_path / "p.csv").write_bytes(data)
        got = read_path_csv(robot, tmp_path / "p.csv")
        want = got if want is None else want
        np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(want[0], mid, rtol=1e-8)
    (tmp_path / "p.csv").write_bytes(b"\xff\x00\x80 not text")
    with pytest.raises(ValueError, match=r"p\.csv: not UTF-8 text"):
        read_path_csv(robot, tmp_path / "p.csv")


# --- ROS trajectory files (YAML, JSON) -----------------------------------------------------

HOSTILE_POSITIONS = [float("nan"), float("inf"), 1e30, True, None, "0.1", "x", [], {}]
HOSTILE_DURATIONS = [
    -1.0, float("nan"), float("inf"), "1.0", None, [], {"secs": 1}, {"sec": 1.5},
    {"secs": -3, "nsecs": 0}, {"sec": 0, "nanosec": 10**9}, {"secs": 0, "nanosec": 0},
]  # fmt: skip


@st.composite
def trajectory_file(draw, robot):
    """A ROS trajectory file, each part with a hostile edit now and then: joint names
    dropped, renamed, duplicated or extra; hostile positions and durations, times
    that decrease; points of the wrong length; the message wrapped as a
    RobotTrajectory, DisplayTrajectory or rosbridge message, or not at all; YAML or
    JSON, possibly truncated or with several YAML documents; a `--fixed` for a joint
    the file lacks or has, or for no joint."""

    def rare() -> bool:
        return draw(st.integers(0, 5)) == 5  # hypothesis favours small integers

    names = list(draw(st.permutations(robot.joint_names)))
    fixed = []
    if draw(st.booleans()):
        pinned = names.pop() if not rare() else draw(st.sampled_from([names[0], "nope"]))
        value = draw(st.sampled_from(["nan", "x", "1e400"])) if rare() else "0.1"
        fixed = ["--fixed", f"{pinned}={value}"]
    if draw(st.booleans()):
        names.append("gripper_joint")  # not the robot's: ignored
    if rare():
        edit = draw(st.sampled_from(["drop", "rename", "duplicate"]))
        if edit == "drop":
            names = names[1:]
        elif edit == "rename":
            names[0] += "_x"
        else:
            names.append(names[0])
    ros2, t = draw(st.booleans()), 0.0
    points = []
    for _ in range(draw(st.integers(0, 4)) if rare() else draw(st.integers(1, 4))):
        row = [float(draw(st.floats(robot.lower[robot.joint_names.index(n)],
                                    robot.upper[robot.joint_names.index(n)])))
               if n in robot.joint_names else 0.0 for n in names]  # fmt: skip
        if rare():
            row[draw(st.integers(0, len(row) - 1))] = draw(st.sampled_from(HOSTILE_POSITIONS))
        if rare():
            row = row[:-1]
        t = max(0.0, t + draw(st.floats(-0.5, 1.0) if rare() else st.floats(0.0, 1.0)))
        sec, nanosec = int(t), int(round((t - int(t)) * 1e9)) % 10**9
        duration = {"sec": sec, "nanosec": nanosec} if ros2 else {"secs": sec, "nsecs": nanosec}
        if rare():
            duration = draw(st.sampled_from([t, *HOSTILE_DURATIONS]))
        points.append({"positions": row, "time_from_start": duration})
    message = {"joint_names": names, "points": points}
    wrap = draw(st.sampled_from(["joint", "robot", "display", "rosbridge"]))
    if wrap != "joint":
        multi = {"joint_names": [], "points": [{"transforms": []}] if rare() else []}
        message = {"joint_trajectory": message, "multi_dof_joint_trajectory": multi}
    if wrap in ("display", "rosbridge"):
        message = {"trajectory": [message] * (2 if rare() else 1)}
    if wrap == "rosbridge":
        message = {"op": "publish", "msg": message}
    if rare():
        message = draw(st.sampled_from([[message], 3, "text", None]))
    suffix = draw(st.sampled_from([".yaml", ".json"]))
    if suffix == ".json":
        text = json.dumps(message)
    else:
        import yaml

        text = yaml.safe_dump(message) + ("---\n{a: 1}\n" if rare() else "---\n")
    raw = text.encode()
    if rare():
        raw = raw[: draw(st.integers(0, len(raw)))]
    return raw, suffix, fixed


@settings(FUZZ, max_examples=40)
@given(data=st.data())
def test_hostile_trajectory_files_are_refused_or_checked_soundly(tmp_path, data, robot):
    """`dlgjk check` on a hostile ROS trajectory file: exit 2 with one line naming the
    file, or verdicts of which none is "free" where coal (float64, our hulls) finds
    contact, and a first-collision time that is the time stamp of the first colliding
    state."""
    from dlgjk_jax._src.checking.path_files import parse_fixed, read_trajectory
    from dlgjk_jax.judges import coal_pair_distances

    raw, suffix, fixed = data.draw(trajectory_file(robot))
    path = tmp_path / f"hostile{suffix}"
    path.write_bytes(raw)
    on_invalid = data.draw(st.sampled_from(["raise", "collision"]))
    args = ["check", str(path), "--json", "--no-progress", "--on-invalid", on_invalid, *fixed]
    rc, out, err = run_cli(args)
    if rc == 2:
        assert err.count("\n") == 1 and path.name in err, err
        return
    assert rc in (0, 3), err
    trajectory = read_trajectory(robot, path, fixed=parse_fixed(fixed[1:], path))
    res = json.loads(out)
    collision = np.array(res["collision"], bool)
    for state, free in zip(trajectory.positions, ~collision, strict=True):
        if free:
            assert np.all(np.isfinite(state))
            assert coal_pair_distances(robot, state).min() > 0, state
    if res["first_collision"] is not None:
        first = trajectory.time_from_start[res["first_collision"]]
        assert res["first_collision_time"] == first


# --- CLI arguments ----------------------------------------------------------------------


def _commands():
    from dlgjk_jax.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    out = {}
    for name, parser in sub.choices.items():
        if name == "bench":
            kinds = next(a for a in parser._actions if a.dest == "what").choices
            for kind, bench in kinds.items():
                out[f"bench {kind}"] = bench
        else:
            out[name] = parser
    return out


COMMAND_PARSERS = _commands()
HOSTILE_ARGS = ["-1", "0", "nan", "inf", "", "x", "1e9", "-", "--", "/nonexistent/f", "ä", "1,2"]


@st.composite
def hostile_argv(draw, command: str):
    """`dlgjk COMMAND` with a few options given hostile values, and one input that is
    surely bad (so no valid job is started): a robot file that is not a robot."""
    parser = COMMAND_PARSERS[command]
    options = [
        a
        for a in parser._actions
        if a.option_strings and a.nargs != 0 and a.dest not in ("help", "robot")
    ]
    argv = command.split()
    if command == "check":
        argv.append(draw(st.sampled_from(["/nonexistent/p.csv", "", "x.csv"])))
    for action in draw(st.lists(st.sampled_from(options), max_size=3, unique_by=id)):
        argv += [action.option_strings[-1], draw(st.sampled_from(HOSTILE_ARGS))]
    return argv


@pytest.fixture(scope="module")
def not_a_robot(tmp_path_factory):
    path = tmp_path_factory.mktemp("bad") / "broken.toml"
    path.write_text('name = "broken"\narms = [1, 2]\n')
    return path


@pytest.mark.parametrize("command", sorted(COMMAND_PARSERS))
@settings(FUZZ, max_examples=12)
@given(data=st.data())
def test_every_command_refuses_hostile_arguments_in_one_line(
    command, data, tmp_path, monkeypatch, not_a_robot
):
    """Hostile values for the command's own options with a broken robot file: exit 2,
    one line on stderr, no traceback, and nothing written to the working folder."""
    monkeypatch.chdir(tmp_path)
    argv = data.draw(hostile_argv(command)) + ["--robot", str(not_a_robot), "--no-progress"]
    before = set(tmp_path.rglob("*"))
    try:
        rc, _, err = run_cli(argv)
    except SystemExit as exit_:  # argparse's refusal
        rc, err = exit_.code, ""
    assert rc == 2, (argv, err)
    assert err.count("\n") <= 1 and "Traceback" not in err, err
    assert set(tmp_path.rglob("*")) == before, "a refused command wrote files"


def test_an_internal_error_is_one_line_with_its_own_exit_code(monkeypatch, capsys):
    """A bug (an exception that is not bad input) is reported in one line with exit
    code 70 (EX_SOFTWARE) and the advice to rerun with --debug."""
    from dlgjk_jax import cli
    from dlgjk_jax._src.cli import robot as robot_command

    def broken(args):
        raise TypeError("a bug")

    monkeypatch.setattr(robot_command, "run", broken)
    rc = cli.main(["robot"])
    err = capsys.readouterr().err
    assert rc == 70 and err.count("\n") == 1 and "internal error" in err and "--debug" in err
    with pytest.raises(TypeError):
        cli.main(["robot", "--debug"])


def test_fuzz_helpers_can_fail():
    """The judge refuses foreign exceptions and messages without the file name."""
    with pytest.raises(AssertionError):
        _refused(TypeError("x"), "a.urdf")
    with pytest.raises(AssertionError):
        _refused(RobotFileError("no file named"), "a.urdf")
    with pytest.raises(AssertionError):
        _assert_sound_robot(_with_nan_collider())


def _with_nan_collider():
    import dataclasses

    robot = dlgjk_jax.load_robot("four_arm")
    bad = dataclasses.replace(robot.colliders[0], points=robot.colliders[0].points * np.nan)
    return dataclasses.replace(robot, colliders=(bad, *robot.colliders[1:]))
