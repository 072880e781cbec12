"""Keys a reader used to drop silently: a misspelled optional key of a robot or model
file, a key given twice in a trajectory file, and a repair accepted at zero
clearance. Each now ends in a one-line error or an honest "not ok", never in a
"free" or "ok" that the file or the judge (coal, float64) does not support."""

import json

import flax.serialization
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import RobotFileError
from dlgjk_jax._src.learning.model_file import ModelError, load_model
from dlgjk_jax.judges import coal_pair_distances

from .helpers import FOUR_ARM_FIXED, FOUR_ARM_JSON, FOUR_ARM_YAML, run_cli
from .robot_files import SHIPPED

LF_BASE = '[[arms]]\nname = "LF"\n'
MOVED = "base = { xyz = [0.0, -100.0, 0.0] }\n"  # LF 100 mm nearer RF (mm, the file's unit)


def test_a_misspelled_robot_key_is_refused_naming_the_nearest(robot, tmp_path):
    """`bsae` for `base`: the arm would be checked at the wrong place. The file with
    the key spelt right describes a robot whose collisions coal confirms, and the
    misspelled one is refused, naming the key, the field path and `base`."""
    text = SHIPPED.read_text()
    assert LF_BASE in text
    good = tmp_path / "good.toml"
    good.write_text(text.replace(LF_BASE, LF_BASE + MOVED))
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(LF_BASE, LF_BASE + MOVED.replace("base", "bsae")))
    moved = dlgjk_jax.load_robot(good)
    # the key matters: states that collide on the described robot are free on four_arm
    q = np.random.default_rng(0).uniform(robot.lower, robot.upper, (400, robot.n_joints))
    res_moved = dlgjk_jax.exact_check(moved, q.astype(np.float32))
    res_home = dlgjk_jax.exact_check(robot, q.astype(np.float32))
    only = np.flatnonzero(res_moved.collision & ~res_home.collision)
    assert len(only) > 0
    assert coal_pair_distances(moved, q[only[0]]).min() < 0  # coal: it does collide
    with pytest.raises(RobotFileError, match=r"arms\[1\]\.bsae: unknown key .*did you mean 'base'"):
        dlgjk_jax.load_robot(bad)


@pytest.mark.parametrize(
    "table, where",
    [
        ('name = "four_arm"\n', "paris"),  # top level: `pairs` misspelled
        ("[units]\n", "lenght"),
        ('type = "prismatic"\n', "uper"),  # a joint
        ("frame = 2\n", "nmae"),  # a collider
    ],
)
def test_unknown_keys_are_refused_in_every_robot_table(tmp_path, table, where):
    text = SHIPPED.read_text()
    assert table in text
    path = tmp_path / "r.toml"
    path.write_text(text.replace(table, table + f"{where} = 1\n", 1))
    with pytest.raises(RobotFileError, match=rf"{where}: unknown key"):
        dlgjk_jax.load_robot(path)


def test_an_unknown_model_metadata_field_is_refused(tmp_path):
    """A model file whose metadata holds a field no writer writes (checksum intact)."""
    from dlgjk_jax._src.learning import model_file

    src = next((SHIPPED.parent.parent / "learning" / "models").glob("four_arm_LF-RF.dlnet"))
    doc = flax.serialization.msgpack_restore(src.read_bytes())
    meta = json.loads(doc["metadata"])
    meta["treshold"] = meta["threshold"]
    doc["metadata"] = json.dumps(meta)
    doc["sha256"] = model_file._digest(doc["params"], doc["metadata"])
    path = tmp_path / "m.dlnet"
    path.write_bytes(flax.serialization.msgpack_serialize(doc))
    with pytest.raises(ModelError, match=r"metadata\.treshold: unknown field; did you mean"):
        load_model(path)
    load_model(src)  # the shipped file itself reads


@pytest.mark.parametrize("name", ["t.yaml", "t.json"])
def test_a_point_with_positions_twice_is_refused(robot, tmp_path, name):
    """The last point gives `positions` twice: first a colliding state (coal: the
    shoulders at -1.2 rad collide), then a free one (-0.8 rad). A reader that keeps the
    last would say "0 colliding"; the file is refused in one line instead."""
    text = FOUR_ARM_YAML if name.endswith("yaml") else FOUR_ARM_JSON
    hit = "[-1.2, -1.2, 0.01, 0.2, 0.2, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0]"
    free = hit.replace("-1.2, -1.2", "-0.8, -0.8")
    assert text.count(hit) == 1
    indent = "\n    " if name.endswith("yaml") else ",\n       "
    twice = text.replace(f"positions: {hit}" if name.endswith("yaml") else f'"positions": {hit}',
                         (f"positions: {hit}{indent}positions: {free}" if name.endswith("yaml")
                          else f'"positions": {hit}{indent}"positions": {free}'))  # fmt: skip
    assert twice != text
    path = tmp_path / name
    path.write_text(twice)
    rc, out, err = run_cli(["check", str(path), "--exact", "--no-progress", *FOUR_ARM_FIXED])
    assert rc == 2 and out == "", (out, err)
    assert err.count("\n") == 1 and "duplicate key 'positions'" in err and str(path) in err, err


@pytest.mark.slow
@pytest.mark.parametrize("clearance", [0.0, 1e-9])
def test_repair_at_zero_clearance_is_not_ok_for_a_colliding_path(robot, clearance):
    """A path through a colliding waypoint, repaired with (almost) no clearance and a
    step too small to move it: not "ok" (it used to be, after 0 steps, because the
    clipped clearance 0 >= 0). Where a repair is "ok", coal finds every state free."""
    from dlgjk_jax._src.checking.repair import repair_path

    from .helpers import colliding_path

    path = colliding_path(robot, np.random.default_rng(12345))
    assert min(coal_pair_distances(robot, s).min() for s in path) < 0
    out = repair_path(robot, path, clearance=clearance, steps=1, rounds=1, learning_rate=1e-7)
    assert not out.ok and out.steps == 1
    with pytest.raises(ValueError, match="clearance must be a finite number >= 0"):
        repair_path(robot, path, clearance=-1e-3)
