"""Sampled DLNet for URDF arm pairs: the statistical bound, the gate, files and CLI.

References: scipy's binomial distribution for the bound, `exact_check` for labels and
verdicts on fresh samples the model never saw."""

import numpy as np
import pytest

pytest.importorskip("yourdfpy", reason="yourdfpy is in the 'test' extra")

import dlgjk_jax  # noqa: E402
from dlgjk_jax._src.learning import sampled
from dlgjk_jax._src.learning.dlnet import TrainConfig  # noqa: E402
from dlgjk_jax._src.learning.model_file import ModelError, load_model, save_model  # noqa: E402

from .robot_files import ARMS  # noqa: E402

pytestmark = pytest.mark.slow  # minutes of compilation or training

SMALL = TrainConfig(hidden=(32, 16), epochs=8, unsafe_weight=20.0, hard_rounds=1)


@pytest.fixture(scope="module")
def robot(twin):
    return dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")  # the model is left-right


@pytest.fixture(scope="module")
def model(robot):
    return sampled.fit_sampled_model(
        robot, "left-right", train_states=20_000, calibrate_states=20_000,
        holdout_states=10_000, cfg=SMALL, progress=False,
    )  # fmt: skip


def test_bound_is_the_binomial_95_percent_bound():
    from scipy.stats import binom

    assert sampled.false_free_bound(0, 1000) == 3 / 1000
    assert binom.pmf(0, 1000, 3 / 1000) < 0.05  # rule of three: (1 - 3/N)^N < e^-3
    for k in (1, 4, 20):
        upper = sampled.false_free_bound(k, 10_000)
        np.testing.assert_allclose(binom.cdf(k, 10_000, upper), 0.05, rtol=1e-6)


def test_inputs_are_the_joints_that_move_the_pair(robot, model):
    assert model.metadata["joints"] == list(robot.joint_names)  # all five move an arm
    q = sampled.sample_states(robot, "left-right", 500, seed=3)
    lower, upper = robot.sample_range
    assert np.all((q >= lower - 1e-6) & (q <= upper + 1e-6))
    assert model.metadata["mode"] == "sampled"
    assert "not certified" in model.metadata["statistical_bound"]["kind"]


def test_fresh_sample_respects_the_held_out_bound(robot, model):
    """States the model never saw (another seed): no collision is called free more
    often than the held-out bound allows (a generous 3x on 20,000 states)."""
    q = sampled.sample_states(robot, "left-right", 20_000, seed=777)
    truth = dlgjk_jax.exact_check(robot, q).collision
    free_by_gate = sampled.sampled_logits(model, q) > model.logit_k
    assert 0.02 < truth.mean() < 0.98
    bound = model.metadata["statistical_bound"]["false_free_rate_upper"]
    assert np.sum(truth & free_by_gate) <= max(3, 3 * bound * len(q))
    assert free_by_gate.mean() > 0.05  # the gate does skip GJK for some states


def test_check_statistical_runs_gjk_on_every_at_risk_state(robot, model):
    q = sampled.sample_states(robot, "left-right", 3000, seed=11)
    q[0, 0] = np.nan
    collision, at_risk = sampled.check_statistical(robot, [model], q, on_invalid="collision")
    exact = dlgjk_jax.exact_check(robot, q, on_invalid="collision").collision
    assert collision[0] and at_risk[0, 0]
    np.testing.assert_array_equal(collision[at_risk[:, 0]], exact[at_risk[:, 0]])
    assert not collision[~at_risk[:, 0]].any()  # the gate's "free": statistical only


def test_check_statistical_wraps_continuous_joints_before_the_cast(robot, model):
    """The continuous elbow 10,000 turns out, in float64: the same verdicts and gate
    decisions as at the wrapped angle (a float32 cast first would move it by ~1e-3 rad)."""
    q = sampled.sample_states(robot, "left-right", 2000, seed=13).astype(np.float64)
    far = q.copy()
    far[:, robot.joint_names.index("l_elbow")] += 2 * np.pi * 10_000
    want = sampled.check_statistical(robot, [model], q)
    got = sampled.check_statistical(robot, [model], far)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert want[0].any() and (~want[0]).any()


def test_model_file_round_trip_and_wrong_robot(robot, model, tmp_path, twin):
    path = save_model(model, tmp_path / "twin.dlnet")
    back = load_model(path, robot, "left-right")
    q = sampled.sample_states(robot, "left-right", 256, seed=5)
    np.testing.assert_array_equal(sampled.sampled_logits(back, q), sampled.sampled_logits(model, q))
    other = dlgjk_jax.load_robot(twin, arms={"left": "l_*", "right": ["r_upper", "r_fore"]})
    with pytest.raises(ModelError, match="trained for robot"):
        load_model(path, other)
    with pytest.raises(ValueError, match="not a sampled model of this robot"):
        sampled.check_statistical(other, [model], sampled.sample_states(other, "left-right", 4, 0))


def test_tail_scale_recovers_an_exponential_tail():
    """The mean excess of the top k over the (k+1)-th of an exponential sample is the
    exponential's scale (memorylessness), with standard error scale / sqrt(k)."""
    from dlgjk_jax._src.learning.sampled import TAIL_ORDER, tail_scale

    rng = np.random.default_rng(3)
    for scale in (0.3, 2.0):
        est = tail_scale(rng.normal(size=5000).clip(max=0) + rng.exponential(scale, 5000))
        assert abs(est - scale) < 4 * scale / np.sqrt(TAIL_ORDER)
    assert tail_scale(np.array([1.0])) == np.inf and tail_scale(np.array([])) == np.inf


def test_pairs_without_a_model_are_checked_by_gjk(twin):
    """A whole robot's pairs that no model covers (here all: the body's, the arms') are
    checked by GJK in every state: the verdicts are exact_check's, the judge of record
    on these hulls (tests/test_urdf_robot.py holds it to coal)."""
    whole = dlgjk_jax.load_robot(twin, arms=ARMS)
    q = sampled.sample_states(whole, "left-body", 500, seed=5)
    collision, at_risk = sampled.check_statistical(whole, [], q)
    np.testing.assert_array_equal(collision, dlgjk_jax.exact_check(whole, q).collision)
    assert at_risk.shape == (500, 0) and 0 < collision.mean() < 1
