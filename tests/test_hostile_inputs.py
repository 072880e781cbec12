"""Hostile inputs found by probing, one test each: every one ends in a clear error that
names the file and the field, or in verdicts coal agrees with, never in a silent
"free" or a deep exception."""

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking.exact import check_state, exact_check
from dlgjk_jax._src.checking.limits import robot_home
from dlgjk_jax._src.robots.types import RobotFileError
from dlgjk_jax.judges import coal_pair_distances

from .helpers import run_cli
from .robot_files import ARMS, SHIPPED, TWO_ARMS

pytest.importorskip("yourdfpy")

URDF_EDITS = {
    "NaN joint origin": (
        '<origin xyz="0 0 0.3"/><axis xyz="0.6 0 0.8"/>',
        '<origin xyz="0 nan 0.3"/><axis xyz="0.6 0 0.8"/>',
        r"joint 'l_elbow': <origin> must be finite",
    ),
    "huge joint origin": (
        '<origin xyz="0 0 0.3"/><axis xyz="0.6 0 0.8"/>',
        '<origin xyz="0 1e19 0.3"/><axis xyz="0.6 0 0.8"/>',
        r"joint 'l_elbow': <origin>: 1e\+19 m exceeds",
    ),
    "infinite axis": ('<axis xyz="0.6 0 0.8"/>', '<axis xyz="inf 0 0.8"/>', "axis must be finite"),
    "NaN mimic multiplier": (
        'multiplier="-0.5"',
        'multiplier="nan"',
        r"joint 'r_grip': <mimic> multiplier must be a finite number",
    ),
    "infinite limit": ('lower="-2" upper="2"', 'lower="-inf" upper="2"', "<limit> lower must be"),
    "infinite box": (
        'box size="0.2 0.05 0.05"',
        'box size="inf 0.05 0.05"',
        r"link 'r_fore' collision\[0\]: box size must be finite",
    ),
    "NaN collision origin": (
        '<origin xyz="0.1 0 0"/>',
        '<origin xyz="0.1 nan 0"/>',
        r"link 'r_fore' collision\[0\]: <origin> must be finite",
    ),
    "mesh without filename": (
        '<sphere radius="0.05"/>',
        "<mesh/>",
        r"link 'l_hand' collision\[0\]: <mesh> needs a filename",
    ),
    "unknown parent link": (
        '<parent link="r_upper"/>',
        '<parent link="nolink"/>',
        "parent link 'nolink' does not exist",
    ),
    "a cylinder of no thickness": (
        'cylinder radius="0.03" length="0.25"',
        'cylinder radius="1e-30" length="0.25"',
        r"link 'l_fore' collision\[0\]: the points are flat",
    ),
}


@pytest.mark.parametrize("case", sorted(URDF_EDITS))
def test_invalid_urdfs_are_refused_naming_file_and_field(tmp_path, case):
    old, new, message = URDF_EDITS[case]
    assert old in TWO_ARMS
    path = tmp_path / "bad.urdf"
    path.write_text(TWO_ARMS.replace(old, new, 1))
    with pytest.raises(RobotFileError, match=message) as err:
        dlgjk_jax.load_robot(path, arms=ARMS)
    assert str(err.value).startswith(str(path))
    rc, _, out = run_cli(["check", "x.csv", "--robot", str(path), "--arms", "left=l_*,right=r_*"])
    assert rc == 2 and out.count("\n") == 1 and "bad.urdf" in out, out


def test_a_nan_mesh_vertex_is_refused_not_dropped(tmp_path):
    cube = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    lines = [f"v {x} {y} {z}" for x, y, z in cube[:7]] + ["v nan 1 1"]
    faces = ["f 1 2 3", "f 5 6 7", "f 1 5 6", "f 2 4 8"]
    (tmp_path / "m.obj").write_text("\n".join(lines + faces) + "\n")
    path = tmp_path / "mesh.urdf"
    path.write_text(TWO_ARMS.replace('<sphere radius="0.05"/>', '<mesh filename="m.obj"/>'))
    with pytest.raises(RobotFileError, match=r"l_hand.*m\.obj: vertex 7 is not finite"):
        dlgjk_jax.load_robot(path, arms=ARMS)


TOML_EDITS = {
    "arms of numbers": (
        lambda t: 'name = "x"\narms = [1, 2]\npairs = []\n',
        r"arms\[0\]: expected a",
    ),
    "no pairs": (
        lambda t: t.replace('pairs = [["LF", "RF"], ["RF", "RS"], ["LF", "LS"]]', "pairs = []"),
        "pairs: name at least one arm pair",
    ),
    "frame = true": (lambda t: t.replace("frame = 2", "frame = true", 1), r"frame: expected"),
    "a joint that is a number": (
        lambda t: 'name = "x"\npairs = [["A", "B"]]\n[[arms]]\nname = "A"\njoints = [3]\n',
        r"joints\[0\]: expected a table",
    ),
    "a collider 2 km away": (lambda t: t.replace("[-343.1, -50.0", "[2e6, -50.0", 1), "exceeds"),
}


@pytest.mark.parametrize("case", sorted(TOML_EDITS))
def test_invalid_toml_robots_are_refused_naming_file_and_field(tmp_path, case):
    edit, message = TOML_EDITS[case]
    path = tmp_path / "bad.toml"
    path.write_text(edit(SHIPPED.read_text()))
    with pytest.raises(RobotFileError, match=message) as err:
        dlgjk_jax.load_robot(path)
    assert str(err.value).startswith(str(path))


@pytest.mark.parametrize(
    "q, message",
    [
        (lambda h: np.stack([h, h]), r"one configuration: q must have shape \(16,\)"),
        (lambda h: h[:5], r"must have shape \(16,\)"),
        (lambda h: h + 0.5j, "real numbers"),
        (lambda h: h > 0, "real numbers"),
    ],
    ids=["batch", "short", "complex", "bool"],
)
def test_check_state_refuses_batches_and_non_real_q(robot, q, message):
    with pytest.raises(ValueError, match=message):
        check_state(robot, q(robot_home(robot)))


@pytest.mark.parametrize("kind", ["list", "int32", "float64"])
def test_check_state_takes_lists_and_integers_with_verdicts_coal_agrees_with(robot, kind, rng):
    """int32 q was read as every state colliding; lists raised AttributeError."""
    lower, upper = robot.sample_range
    states = np.round(rng.uniform(lower, upper, (2, robot.n_joints)))  # integral values
    states = np.clip(states, np.ceil(lower), np.floor(upper))
    for s in states:
        q = {"list": s.tolist(), "int32": s.astype(np.int32), "float64": s}[kind]
        got = check_state(robot, q)
        d = coal_pair_distances(robot, s).min()
        if abs(d) > 1e-4:  # clear of contact
            assert bool(got.collision) == (d <= 0), (s, d)


def test_complex_and_boolean_q_are_refused_by_every_checker(robot):
    """A complex q lost its imaginary part in every checker (the guard too)."""
    home = robot_home(robot)[None]
    guard = dlgjk_jax.Guard.pretrained(robot)
    for bad in (home + 0.5j, home > 0, np.array([["a"] * robot.n_joints])):
        with pytest.raises(ValueError, match="real numbers"):
            exact_check(robot, bad)
        with pytest.raises(ValueError, match="real numbers"):
            dlgjk_jax.check_path(robot, np.repeat(bad, 2, axis=0))
        with pytest.raises(ValueError, match="real numbers"):
            guard.allow(bad[0])
    with pytest.raises(ValueError, match="real numbers"):
        dlgjk_jax.forward_kinematics(robot, home + 0.5j)


def test_train_on_a_one_arm_urdf_with_arm_pairs_only_is_a_one_line_error(twin):
    rc, _, err = run_cli(
        ["train", "--robot", str(twin), "--arms", "left=l_*", "--pairs", "arms", "--no-progress"]
    )
    assert rc == 2 and err.count("\n") == 1 and "make no pair to check" in err, err


@pytest.mark.parametrize(
    "pairs, message",
    [
        ([], "pairs: name at least one arm pair"),
        ([("LF", "XX")], r"pairs: \('LF', 'XX'\) is not an arm pair"),
        ([("RF", "LF")], r"pairs: \('RF', 'LF'\) is not an arm pair"),
        ([3], "pairs: 3 is not an arm pair"),
    ],
)
def test_bad_pair_selections_are_one_value_error_naming_pairs(robot, pairs, message):
    """Every entry that takes `pairs=` refuses an empty or unknown selection in one
    ValueError; `"LF-RF"` (alone or in a list) is one pair, not its characters."""
    from dlgjk_jax._src.checking.repair import repair_path

    q = robot_home(robot)[None].astype(np.float32)
    for call in (
        lambda: exact_check(robot, q, pairs=pairs),
        lambda: dlgjk_jax.DLGJK(robot, [], pairs=pairs),
        lambda: repair_path(robot, np.repeat(q, 3, 0), pairs=pairs),
    ):
        with pytest.raises(ValueError, match=message):
            call()
    for one in ("LF-RF", ["LF-RF"], [("LF", "RF")]):
        res = exact_check(robot, q, pairs=one)
        assert res.pair_collision.shape == (1, 1)
