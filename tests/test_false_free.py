"""Ways to a false "free" around the checker, each closed where the rule lives.

Every test walks one input path a user has (joint values, model files, TOML, URDF,
CSV, the CLI) with an input that once got a "free" verdict that was not true, or a
hang, and checks that it now ends in a "collision" verdict or a clear error. Judges
are independent of the product: yourdfpy's float64 forward kinematics with coal's
distances, closed-form file contents, and the exit codes of the command line.
"""

import dataclasses
import json
import tomllib

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import DLGJK, Guard, RobotFileError
from dlgjk_jax._src.checking import path_files
from dlgjk_jax._src.learning import grids, reduction
from dlgjk_jax._src.learning.model_file import PairModel
from dlgjk_jax._src.robots.toml_reader import robot_from_dict
from dlgjk_jax._src.tools.viewer import scene_state
from dlgjk_jax.judges import coal_hull

from .helpers import _write_csv, path_file, run_cli
from .robot_files import ARMS, SHIPPED, TWO_ARMS

yourdfpy = pytest.importorskip("yourdfpy", reason="yourdfpy is in the 'test' extra")
coal = pytest.importorskip("coal", reason="coal is in the 'test' extra")


CONTACT_M = 1e-4  # judge's distances this close to 0 are neither clearly free nor overlapping
TURNS = (1_000, 10_000, 100_000)


# -- continuous joints far from zero -------------------------------------------------------


def judge_distances(path, robot, q):
    """(S,) float64 signed distance between the arms: yourdfpy frames of the values as
    given (no wrapping), coal on the posed hulls (negative: overlap)."""
    model = yourdfpy.URDF.load(str(path), load_meshes=False, load_collision_meshes=False)

    out = []
    for state in q:
        model.update_cfg(dict(zip(robot.joint_names, state, strict=True)))
        posed = []
        for c in robot.colliders:
            t = model.get_transform(robot.links[c.link].name, "base")
            posed.append(coal_hull(c.points @ t[:3, :3].T + t[:3, 3]))
        out.append(
            min(
                coal.distance(posed[i], coal.Transform3s(), posed[j], coal.Transform3s(),
                              coal.DistanceRequest(), coal.DistanceResult())
                for i, j in robot.collider_pairs("left", "right")
            )
        )  # fmt: skip
    return np.array(out)


@pytest.mark.slow
def test_continuous_joints_many_turns_out_keep_their_verdicts(twin):
    """States whose verdict hangs on the continuous elbow's angle (it flips when the
    elbow turns by 0.03 rad, float32's spacing at 100,000 turns), with the elbow 1,000
    to 100,000 turns out in float64: every checker entry (and the view) says collision
    where the judge sees overlap, and free where it sees clearance."""
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")  # the judge: arm against arm
    elbow = robot.joint_names.index("l_elbow")
    rng = np.random.default_rng(7)
    q = rng.uniform(*robot.sample_range, (6000, robot.n_joints))
    q[:, 0] = 0.0
    q[:, 1], q[:, 3] = rng.uniform(0, 1.4, len(q)), rng.uniform(-1.4, 0, len(q))
    turned = q.copy()
    turned[:, elbow] += 0.03
    base = dlgjk_jax.exact_check(robot, q).collision  # float64: x64 is on (conftest)
    q = q[base != dlgjk_jax.exact_check(robot, turned).collision][:80]
    assert len(q) >= 20  # pre-selected by the product; the judge decides below
    for turns in TURNS:
        far = q.copy()
        far[:, elbow] += 2 * np.pi * turns
        d = judge_distances(twin, robot, far)
        overlap, clear = d < -CONTACT_M, d > CONTACT_M
        assert overlap.sum() >= 5 and clear.sum() >= 5  # both verdicts are exercised
        for res in (
            dlgjk_jax.exact_check(robot, far).collision,
            dlgjk_jax.check_path(robot, far).collision,
            scene_state(robot, far).collision,  # what `dlgjk view` shows
        ):
            assert res[overlap].all(), f"false 'free' at {turns} turns"
            assert not res[clear].any()


@pytest.mark.slow
def test_unwrapped_continuous_values_inside_jit_count_as_colliding(twin):
    """The jitted kernel gets no wrapping: a value beyond [-pi, pi] is out of range."""
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")  # the judge: arm against arm
    q = np.zeros(robot.n_joints, np.float32)
    q[robot.joint_names.index("l_elbow")] = np.float32(2 * np.pi * 1000 + 0.1)
    assert bool(dlgjk_jax.check_state(robot, q).collision)


@pytest.mark.slow
def test_path_segments_follow_the_unwrapped_motion(twin):
    """3.1 -> 3.2 rad on a continuous joint is a short turn: the segment is judged on
    the short turn, whatever the wrapped states look like."""
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")  # the judge: arm against arm
    elbow = robot.joint_names.index("l_elbow")
    q = np.zeros((2, robot.n_joints))
    q[:, elbow] = [3.1, 3.2]
    short = dlgjk_jax.check_path(robot, q, segments=True)
    wrapped = dlgjk_jax.check_path(robot, np.where(q > np.pi, q - 2 * np.pi, q), segments=True)
    assert short.segment_certified.all()
    # the wrapped values interpolate the long way round: more splits, the same verdict
    np.testing.assert_array_equal(short.collision, wrapped.collision)


def _continuous_elbows(robot):
    """four_arm with continuous elbows (they move no collider, so the shipped models'
    certificate still holds): the Guard's NumPy path meets continuous joints."""
    types = tuple("continuous" if n.endswith(".elbow") else t
                  for n, t in zip(robot.joint_names, robot.joint_types, strict=True))  # fmt: skip
    elbows = np.array([t == "continuous" for t in types])
    variant = dataclasses.replace(
        robot,
        joint_types=types,
        lower=np.where(elbows, -np.inf, robot.lower),
        upper=np.where(elbows, np.inf, robot.upper),
        fingerprint=robot.fingerprint + "+continuous-elbows",
    )
    models = [
        PairModel(m.params, {**m.metadata, "robot_fingerprint": variant.fingerprint})
        for m in DLGJK.pretrained(robot).models
    ]
    return variant, models


@pytest.mark.slow
def test_guard_wraps_continuous_joints_in_float64(robot):
    variant, models = _continuous_elbows(robot)
    guard = Guard(variant, models)
    rng = np.random.default_rng(3)
    q = rng.uniform(*variant.sample_range, (200, variant.n_joints))
    elbows = np.array([n.endswith(".elbow") for n in variant.joint_names])
    want = ~dlgjk_jax.exact_check(variant, q.astype(np.float32)).collision
    for turns in TURNS:
        far = q + elbows * 2 * np.pi * turns
        got = np.array([guard.allow(x) for x in far])
        np.testing.assert_array_equal(got, want)
    assert want.any() and (~want).any()


# -- paper-mode models ----------------------------------------------------------------------


def test_paper_mode_models_need_an_explicit_opt_in(robot):
    shipped = DLGJK.pretrained(robot).models
    paper = [PairModel(m.params, {**m.metadata, "mode": "paper", "margin_m": 0.0}) for m in shipped]
    with pytest.raises(dlgjk_jax.ModelError, match="grid-only"):
        DLGJK(robot, paper)
    with pytest.raises(dlgjk_jax.ModelError, match="grid-only"):
        Guard(robot, paper)
    with pytest.warns(UserWarning, match="grid-only"):
        loose = DLGJK(robot, paper, trust="grid-only")
    q = dlgjk_jax.demo_path(robot)[:50]
    assert loose.check(q).certified is False
    assert dlgjk_jax.check_path(robot, q, checker=loose).certified is False
    assert DLGJK(robot, shipped).check(q).certified is True
    thin = [PairModel(m.params, {**m.metadata, "margin_m": 1e-4}) for m in shipped]
    with pytest.raises(dlgjk_jax.ModelError, match="below the certified margin"):
        DLGJK(robot, thin)  # "certified" with too small a margin is not certified
    sampled = [PairModel(m.params, {**m.metadata, "mode": "sampled"}) for m in shipped]
    with pytest.raises(dlgjk_jax.ModelError, match="check_statistical"):
        DLGJK(robot, sampled, trust="grid-only")


# -- duplicate names and malformed CSV ------------------------------------------------------


def test_duplicate_joint_names_in_toml_are_refused():
    data = tomllib.loads(SHIPPED.read_text())
    lf = next(a for a in data["arms"] if a["name"] == "LF")
    lf["joints"][0]["name"] = "shoulder"  # LF.lift renamed: two LF.shoulder joints
    with pytest.raises(RobotFileError, match=r"arms\[1\]\.joints\[1\]\.name.*LF\.shoulder"):
        robot_from_dict(data, source="dup.toml")


def test_duplicate_joint_names_in_urdf_are_refused(tmp_path):
    path = tmp_path / "dup.urdf"
    path.write_text(TWO_ARMS.replace('joint name="r_shoulder"', 'joint name="l_shoulder"'))
    with pytest.raises(RobotFileError, match="joint name 'l_shoulder' is used twice"):
        dlgjk_jax.load_robot(path, arms=ARMS)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda h, rows: (h + [h[0]], [r + [r[0]] for r in rows]), "more than once"),
        (lambda h, rows: (h, [rows[0] + ["0.1"]] + rows[1:]), "line 2: 17 cells"),
        (lambda h, rows: (h, [rows[0][:-1]] + rows[1:]), "line 2: 15 cells"),
        (lambda h, rows: (h, []), "no states"),
    ],
    ids=["duplicate-column", "extra-cell", "missing-cell", "header-only"],
)
def test_malformed_path_csv_is_an_error(robot, tmp_path, edit, message):
    header = list(robot.joint_names)
    rows = [[f"{v:.6f}" for v in q] for q in dlgjk_jax.demo_path(robot)[:5]]
    header, rows = edit(header, rows)
    path = _write_csv(tmp_path / "p.csv", header, rows)
    with pytest.raises(ValueError, match=message):
        path_files.read_path_csv(robot, path)
    rc, _, err = run_cli(["check", str(path), "--exact", "--no-progress"])
    assert rc == 2 and message.split(":")[0] in err and "Traceback" not in err


@pytest.mark.slow
def test_check_refuses_zero_states_and_si_values_read_as_motor_units(robot, tmp_path):
    with pytest.raises(ValueError, match="no states"):
        dlgjk_jax.check_path(robot, np.zeros((0, robot.n_joints)))
    q = dlgjk_jax.demo_path(robot)[::20]  # 40 states, some colliding
    si = path_file(tmp_path / "si.csv", robot, q)
    rc, out, _ = run_cli(["check", str(si), "--exact", "--json", "--no-progress"])
    assert rc == 3 and json.loads(out)["colliding_states"] > 0
    rc, _, err = run_cli(["check", str(si), "--exact", "--motor-units", "--no-progress"])
    assert rc == 2 and "looks like SI" in err
    motor = path_file(
        tmp_path / "m.csv", robot, np.where(robot.is_prismatic, q * 1e3, np.degrees(q))
    )
    rc, out, _ = run_cli(
        ["check", str(motor), "--exact", "--motor-units", "--json", "--no-progress"]
    )
    assert rc == 3 and json.loads(out)["colliding_states"] > 0


# -- the DL-Train reduction, decided from the tree ------------------------------------------


def waist_toml() -> str:
    """four_arm with a revolute waist joint before each lift (colliders on frame 3)."""
    waist = (
        '[[arms.joints]]\nname = "waist"\ntype = "revolute"\nlower = -30.0\nupper = 30.0\n'
        "step = 0.5\n\n"
    )
    text = SHIPPED.read_text().replace("frame = 2", "frame = 3")
    return text.replace('[[arms.joints]]\nname = "lift"', waist + '[[arms.joints]]\nname = "lift"')


def test_a_joint_before_the_lift_breaks_the_reduction(tmp_path):
    path = tmp_path / "waist.toml"
    path.write_text(waist_toml())
    robot = dlgjk_jax.load_robot(path)
    assert robot.joint_names[:3] == ("LS.waist", "LS.lift", "LS.shoulder")
    with pytest.raises(reduction.ReductionError, match=r"LF\.waist"):
        grids.dl_train_grid(robot, "LF-RF")
    with pytest.raises(reduction.ReductionError, match=r"waist"):
        dlgjk_jax.reduced_coordinates(robot, "LF-RF", np.zeros(robot.n_joints))
    rc, _, err = run_cli(["dataset", "--robot", str(path), "--pair", "LF-RF",
                          "--out", str(tmp_path / "data"), "--no-progress"])  # fmt: skip
    assert rc == 2 and "waist" in err and not (tmp_path / "data").exists()


def test_the_tree_rule_accepts_the_shipped_pairs_and_refuses_crossed_lifts(robot):
    for pair in robot.pairs:
        assert len(set(reduction.pair_joints(robot, pair))) == 4
    data = tomllib.loads(SHIPPED.read_text())
    lf = next(a for a in data["arms"] if a["name"] == "LF")
    lf["joints"][0]["type"], lf["joints"][1]["type"] = "revolute", "prismatic"
    crossed = robot_from_dict(data, source="crossed.toml")
    with pytest.raises(reduction.ReductionError, match="prismatic lift"):
        reduction.pair_joints(crossed, "LF-RF")


# -- URDF trees ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "edit, message",
    [
        (  # torso hangs below l_hand, which hangs below torso
            lambda s: s.replace(
                '<joint name="waist" type="revolute"><parent link="base"/>',
                '<joint name="waist" type="revolute"><parent link="l_hand"/>',
            ),
            "cycle",
        ),
        (
            lambda s: s.replace("</robot>", '<link name="spare"/></robot>'),
            "2 root links",
        ),
        (
            lambda s: s.replace('<link name="head">', '<link name="torso"/><link name="head">'),
            "link name 'torso' is used twice",
        ),
        (
            lambda s: s.replace(
                "</robot>",
                '<joint name="extra" type="fixed"><parent link="head"/><child link="l_hand"/>'
                "</joint></robot>",
            ),
            "two parent joints",
        ),
    ],
    ids=["cycle", "two-roots", "duplicate-link", "two-parents"],
)
def test_urdf_that_is_not_a_tree_is_refused_quickly(tmp_path, edit, message):
    path = tmp_path / "bad.urdf"
    path.write_text(edit(TWO_ARMS))
    with pytest.raises(RobotFileError, match=message):
        dlgjk_jax.load_robot(path, arms=ARMS)


# -- every command runs ----------------------------------------------------------------------
