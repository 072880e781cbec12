"""The robot description format: four_arm's content and clear errors on bad files."""

import math
import pathlib
import tomllib

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import RobotFileError
from dlgjk_jax._src.robots.io import ROBOTS_DIR
from dlgjk_jax._src.robots.toml_reader import robot_from_dict

MM = 1e-3
DEG = math.pi / 180


def test_four_arm_names_and_limits(robot):
    assert robot.arm_names == ("LS", "LF", "RF", "RS")
    assert robot.joint_names[:4] == ("LS.lift", "LS.shoulder", "LS.elbow", "LS.wrist")
    assert len(robot.joint_names) == 16
    assert robot.pairs == (("LF", "RF"), ("RF", "RS"), ("LF", "LS"))
    # Table 1, in SI: lift 0..500 mm by 10 mm, the rest -90..90 deg by 0.5 deg.
    lift = [robot.joint_index(a, "lift") for a in robot.arm_names]
    np.testing.assert_allclose(robot.lower[lift], 0.0)
    np.testing.assert_allclose(robot.upper[lift], 0.5)
    np.testing.assert_allclose(robot.step[lift], 0.01)
    rot = [i for i in range(16) if i not in lift]
    np.testing.assert_allclose(robot.lower[rot], -math.pi / 2)
    np.testing.assert_allclose(robot.upper[rot], math.pi / 2)
    np.testing.assert_allclose(robot.step[rot], 0.5 * DEG)


def test_table2_rows_verbatim(robot):
    rf = robot.dh[robot.arm_index("RF")]
    lf = robot.dh[robot.arm_index("LF")]
    table2_rf = [(90, 780, 125, 90), (-90, 351, 346, -90), (0, 182, 0, 90), (0, 0, 0, 0)]
    table2_lf = [(90, 780, -125, 90), (90, 351, 346, -90), (0, 182, 0, 90), (0, 0, 0, 0)]
    for got, want in ((rf, table2_rf), (lf, table2_lf)):
        want = np.array([[t * DEG, d * MM, a * MM, al * DEG] for t, d, a, al in want])
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_colliders_per_arm(robot):
    for arm in robot.arm_names:
        cols = [c for c in robot.colliders if c.arm == arm]
        assert {c.name for c in cols} >= {"shoulder_housing", "upper_arm", "elbow_housing"}
        for c in cols:
            assert c.frame == 2 and c.points.shape[1] == 3 and len(c.points) >= 4
            # sized from the D-H lengths: everything within ~0.5 m of T2's origin
            assert np.abs(c.points).max() < 0.5


def test_fingerprint_ignores_formatting(tmp_path):
    text = (ROBOTS_DIR / "four_arm.toml").read_text()
    other = tmp_path / "same.toml"
    other.write_text("# a comment\n" + text.replace("\n[[arms]]", "\n\n# an arm\n[[arms]]"))
    a = dlgjk_jax.load_robot("four_arm")
    b = dlgjk_jax.load_robot(other)
    assert a.fingerprint == b.fingerprint and a == b and hash(a) == hash(b)


def _base():
    return tomllib.loads((ROBOTS_DIR / "four_arm.toml").read_text())


def _expect(data, *fragments):
    with pytest.raises(RobotFileError) as err:
        robot_from_dict(data, source="bad.toml")
    for f in fragments:
        assert f in str(err.value), str(err.value)


def test_error_missing_key():
    data = _base()
    del data["arms"][1]["joints"][2]["lower"]
    _expect(data, "bad.toml", "arms[1].joints[2].lower", "missing")


def test_error_non_finite():
    data = _base()
    data["arms"][0]["joints"][0]["d"] = float("nan")
    _expect(data, "bad.toml", "arms[0].joints[0].d", "finite")
    data = _base()
    data["arms"][2]["colliders"][1]["points"][3][1] = float("inf")
    _expect(data, "arms[2].colliders[1].points[3]", "finite")


def test_error_too_few_points():
    data = _base()
    data["arms"][0]["colliders"][0]["points"] = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    _expect(data, "arms[0].colliders[0].points", "at least 4")


def test_error_coplanar():
    data = _base()
    data["arms"][3]["colliders"][2]["points"] = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]
    _expect(data, "arms[3].colliders[2].points", "coplanar")


def test_error_unknown_arm_in_pairs():
    data = _base()
    data["pairs"].append(["LF", "XX"])
    _expect(data, "pairs[3]", "unknown arm name 'XX'")


def test_error_missing_file(tmp_path):
    with pytest.raises(RobotFileError, match="no such robot file"):
        dlgjk_jax.load_robot(tmp_path / "nothere.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("name = [")
    with pytest.raises(RobotFileError, match="broken.toml: not valid TOML"):
        dlgjk_jax.load_robot(bad)


@pytest.mark.slow
def test_collider_on_other_frame_and_metres(tmp_path):
    """The format takes colliders on any frame and SI units."""
    text = """
name = "two_link"
pairs = [["A", "B"]]
[units]
length = "m"
angle = "rad"
[[arms]]
name = "A"
[[arms.joints]]
name = "lift"
type = "prismatic"
lower = 0.0
upper = 0.5
[[arms.colliders]]
frame = 0
points = [[0,0,0],[0.1,0,0],[0,0.1,0],[0,0,0.1]]
[[arms]]
name = "B"
base = { xyz = [1.0, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }
[[arms.joints]]
name = "lift"
type = "prismatic"
lower = 0.0
upper = 0.5
[[arms.colliders]]
frame = 1
points = [[0,0,0],[0.1,0,0],[0,0.1,0],[0,0,0.1]]
"""
    path = tmp_path / "two_link.toml"
    path.write_text(text)
    robot = dlgjk_jax.load_robot(path)
    assert robot.colliders[0].frame == 0 and robot.colliders[1].frame == 1
    res = dlgjk_jax.exact_check(robot, np.array([0.0, 0.0]))
    # A's tetrahedron reaches x = 0.1, B's starts at x = 1.0: 0.9 m apart.
    np.testing.assert_allclose(res.distance, 0.9, atol=1e-5)
    assert not res.collision


def test_shipped_robot_file_is_generated_file():
    """four_arm.toml is what tools/make_four_arm.py writes (no hand edits drift)."""
    import runpy

    root = pathlib.Path(__file__).resolve().parents[1]
    script = root / "tools" / "make_four_arm.py"
    if not script.exists():
        pytest.skip("tools/ not present")
    ns = runpy.run_path(str(script), run_name="not_main")
    shapes = ns["colliders"](np.random.default_rng(ns["SEED"]))
    robot = dlgjk_jax.load_robot("four_arm")
    for c in robot.colliders:
        want = np.round(shapes[c.name], 1) * MM
        # the file holds all points; the robot keeps the hull vertices, a subset
        dists = np.linalg.norm(c.points[:, None] - want[None], axis=-1).min(1)
        assert dists.max() < 1e-9


def test_a_boolean_is_not_a_number_or_an_index():
    data = _base()
    data["arms"][0]["colliders"][0]["frame"] = True  # not frame 1
    _expect(data, "bad.toml", "arms[0].colliders[0].frame", "True")
