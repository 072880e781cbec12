"""Collider pairs that collide in almost every state (`checking.pair_survey`, `dlgjk
robot`): judged by the geometry of a robot built so that one pair always overlaps
(a cylinder turning about its own axis inside a plate, on a short lift so that the two
are not joined by one joint), one never does, and one sometimes does; then disabled by
the SRDF lines the command prints."""

import json
import warnings

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking import pair_survey, state_check

from .helpers import run_cli, run_json

CELL = """<?xml version="1.0"?>
<robot name="cell">
  <link name="world"/>
  <link name="plate"><collision><geometry><box size="0.4 0.4 0.1"/></geometry></collision></link>
  <link name="l_arm"><collision><origin xyz="0.15 0 0"/>
    <geometry><box size="0.3 0.05 0.05"/></geometry></collision></link>
  <link name="r_root"><collision><geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </collision></link>
  <link name="r_far"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <joint name="plate_fix" type="fixed"><parent link="world"/><child link="plate"/></joint>
  <joint name="l_turn" type="revolute"><parent link="plate"/><child link="l_arm"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="r_mount"/>
  <joint name="r_lift" type="prismatic"><parent link="world"/><child link="r_mount"/>
    <axis xyz="0 0 1"/><limit lower="0" upper="0.02" effort="1" velocity="1"/></joint>
  <joint name="r_spin" type="revolute"><parent link="r_mount"/><child link="r_root"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="r_slide" type="prismatic"><parent link="r_mount"/><child link="r_far"/>
    <origin xyz="0 0 2"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""
ARMS = {"left": ["plate", "l_arm"], "right": ["r_root", "r_far"]}


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    path = tmp_path_factory.mktemp("cell") / "cell.urdf"
    path.write_text(CELL)
    return path


def test_the_always_overlapping_pair_is_listed_and_no_other(cell):
    robot = dlgjk_jax.load_robot(cell, arms=ARMS)
    fractions = pair_survey.colliding_fractions(robot, states=300)
    col_a, col_b, _ = dlgjk_jax.collider_pair_table(robot)
    names = [
        (robot.links[robot.colliders[a].link].name, robot.links[robot.colliders[b].link].name)
        for a, b in zip(col_a, col_b, strict=True)
    ]
    by_pair = dict(zip(names, fractions, strict=True))
    assert by_pair[("plate", "r_root")] == 1.0  # the cylinder spins inside the plate
    assert by_pair[("plate", "r_far")] == 0.0 and by_pair[("l_arm", "r_far")] == 0.0
    assert 0.0 < by_pair[("l_arm", "r_root")] < 1.0  # the arm swings down onto the cylinder
    listed = pair_survey.nearly_always_colliding(robot, states=300)
    assert [(p.link_a, p.link_b) for p in listed] == [("plate", "r_root")]


def test_fractions_agree_with_pinocchio_on_the_same_states(cell):
    """The judge: Pinocchio + coal in float64 on the same hulls and states, pair by pair."""
    pytest.importorskip("pinocchio", reason="Pinocchio is in the 'test' extra")
    from dlgjk_jax.judges import PinocchioReference

    robot = dlgjk_jax.load_robot(cell, arms=ARMS)
    lower, upper = robot.sample_range
    q = np.random.default_rng(0).uniform(lower, upper, (200, robot.n_joints)).astype(np.float32)
    fractions = pair_survey.colliding_fractions(robot, states=200, seed=0)
    coal = PinocchioReference(robot).distances(q.astype(np.float64))  # (S, K) metres
    assert coal.shape[1] == len(fractions)
    near = np.abs(coal) < 1e-4  # float32 at contact may go either way
    coal_hit = coal <= 0
    for k in range(len(fractions)):
        ok = ~near[:, k]
        ours = fractions[k] * 200
        assert abs(ours - coal_hit[:, k].sum()) <= near[:, k].sum(), k
        assert ok.any()


def test_dlgjk_robot_prints_the_srdf_lines_that_disable_them(cell, tmp_path):
    """The pairs, once: the command's own survey, without the load-time warning (which
    `--samples 0`, no survey, keeps)."""
    arms = ["--arms", "left=plate,l_arm", "--arms", "right=r_root,r_far"]
    rc, out, err = run_cli(["robot", str(cell), *arms, "--samples", "300", "--json"])
    res = json.loads(out)
    assert rc == 0 and "collide in all" not in err, err
    (pair,) = res["nearly_always_colliding"]
    assert (pair["link_a"], pair["link_b"], pair["fraction"]) == ("plate", "r_root", 1.0)
    srdf = tmp_path / "cell.srdf"
    lines = pair_survey.srdf_lines([pair_survey.CollidingPair(**pair)])
    srdf.write_text(
        '<?xml version="1.0"?>\n<robot name="cell">\n' + "\n".join(lines) + "\n</robot>\n"
    )
    rc, res = run_json(["robot", str(cell), *arms, "--srdf", str(srdf), "--samples", "300"])
    assert rc == 0 and res["nearly_always_colliding"] == []
    rc, out, err = run_cli(["robot", str(cell), *arms, "--samples", "0", "--json"])
    assert rc == 0 and "nearly_always_colliding" not in json.loads(out)
    assert "collide in all" in err or not state_check.available(), err


@pytest.mark.skipif(not state_check.available(), reason="load-time survey: native kernel")
def test_loading_warns_once_about_pairs_that_always_collide(cell, tmp_path):
    """One warning at load, naming the always-colliding pair and `dlgjk robot`; none
    once an SRDF disables it; none for a robot where no pair always collides."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        dlgjk_jax.load_robot(cell, arms=ARMS)
    (warning,) = [w for w in caught if issubclass(w.category, pair_survey.AlwaysCollidingWarning)]
    assert "1 collider pair(s)" in str(warning.message) and "plate-r_root" in str(warning.message)
    assert "dlgjk robot" in str(warning.message)
    srdf = tmp_path / "cell.srdf"
    srdf.write_text('<robot name="cell"><disable_collisions link1="plate" link2="r_root"/></robot>')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        dlgjk_jax.load_robot(cell, arms=ARMS, srdf=srdf)
        dlgjk_jax.load_robot("example:baxter")  # its SRDF disables its overlapping covers
    with pytest.warns(pair_survey.AlwaysCollidingWarning, match="left_upper_elbow_visual"):
        dlgjk_jax.load_robot("example:baxter", srdf=False)
