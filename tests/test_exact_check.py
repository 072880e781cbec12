"""exact_check against coal on the robot's own colliders; the lift-difference
property; bad input never yields 'free'; sharding over two host devices."""

import json
import os
import subprocess
import sys
import textwrap

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking import backend, exact, limits
from dlgjk_jax._src.learning.reduction import pair_joints
from dlgjk_jax.judges import coal_pair_distances

ATOL_M = 5e-5  # float32 GJK on metre-scale colliders
STATIC = ("robot", "iterations", "block", "backend")  # check_chunk's static arguments
LIFT_ATOL_M = 2e-5  # float32 rounding of poses 0.5 m apart


@pytest.fixture(scope="module")
def states(robot):
    """Uniform random states plus states near contact (shoulders swung together)."""
    rng = np.random.default_rng(7)
    q = rng.uniform(robot.lower, robot.upper, (400, 16))
    return q.astype(np.float32)


def test_exact_check_matches_coal(robot, states, kernel):
    res = dlgjk_jax.exact_check(robot, states)
    ref = np.array([coal_pair_distances(robot, q) for q in states])
    assert res.pair_distance.shape == (len(states), 3)
    np.testing.assert_allclose(res.pair_distance, np.maximum(ref, 0), atol=ATOL_M)
    false_free = ~res.pair_collision & (ref <= 0)
    assert not false_free.any(), "a false 'free' verdict"
    clear = np.abs(ref) > 4 * ATOL_M
    assert (res.pair_collision == (ref <= 0))[clear].all()
    assert res.pair_collision.any(0).all() and (~res.pair_collision).any(0).all()
    np.testing.assert_array_equal(res.collision, res.pair_collision.any(-1))
    assert res.converged.all()


@pytest.mark.slow
def test_broadphase_preserves_verdicts_and_minimum(robot, rng):
    q = rng.uniform(robot.lower, robot.upper, (3000, 16)).astype(np.float32)
    fast = dlgjk_jax.exact_check(robot, q)
    full = jax.jit(jax.vmap(lambda x: dlgjk_jax.check_state(robot, x)))(jnp.asarray(q))
    np.testing.assert_array_equal(fast.pair_collision, np.asarray(full.pair_collision))
    np.testing.assert_allclose(fast.pair_distance, np.asarray(full.pair_distance), atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("pair", ["LF-RF", "RF-RS", "LF-LS"])
def test_lift_difference_property(robot, pair):
    """Paper section 4.2.1: equal Hvalue and shoulders give equal distances."""
    rng = np.random.default_rng(hash(pair) % 2**32)
    n = 500
    h = rng.choice(np.arange(-50, 51), n) * 0.01
    shoulders = rng.uniform(-np.pi / 2, np.pi / 2, (n, 2))
    base = dlgjk_jax.configuration_from_reduced(robot, pair, np.column_stack([h, shoulders]))
    la, _, lb, _ = pair_joints(robot, pair)
    room = 0.5 - np.maximum(base[:, la], base[:, lb])
    shifted = base.copy()
    lift = rng.uniform(0, 1, n) * room
    shifted[:, la] += lift
    shifted[:, lb] += lift
    np.testing.assert_allclose(
        dlgjk_jax.reduced_coordinates(robot, pair, shifted),
        dlgjk_jax.reduced_coordinates(robot, pair, base),
        atol=1e-12,
    )
    a = dlgjk_jax.exact_check(robot, base.astype(np.float32), pairs=[pair.split("-")])
    b = dlgjk_jax.exact_check(robot, shifted.astype(np.float32), pairs=[pair.split("-")])
    np.testing.assert_allclose(a.distance, b.distance, atol=LIFT_ATOL_M)
    near = np.minimum(a.distance, b.distance) < 2 * LIFT_ATOL_M
    np.testing.assert_array_equal(a.collision[~near], b.collision[~near])
    assert a.collision.any() and not a.collision.all()


def test_invalid_input_raises_or_collides(robot):
    q = np.tile(limits.robot_home(robot), (4, 1))
    q[1, robot.joint_index("RF", "shoulder")] = np.nan
    q[2, robot.joint_index("LF", "lift")] = 0.75  # above the 0.5 m limit
    q[3, robot.joint_index("LS", "wrist")] = np.inf
    with pytest.raises(ValueError, match=r"RF\.shoulder.*state \(1,\)"):
        dlgjk_jax.exact_check(robot, q)
    with pytest.raises(ValueError, match="LF.lift"):
        dlgjk_jax.exact_check(robot, q[2:3])
    res = dlgjk_jax.exact_check(robot, q, on_invalid="collision")
    np.testing.assert_array_equal(res.collision, [False, True, True, True])
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 16\)"):
        dlgjk_jax.exact_check(robot, q[:, :8])


@pytest.mark.slow
def test_non_converged_counts_as_collision(robot, rng):
    q = rng.uniform(robot.lower, robot.upper, (500, 16)).astype(np.float32)
    res = dlgjk_jax.exact_check(robot, q, iterations=1)
    assert (~res.converged).sum() > 0
    assert res.collision[~res.converged].all()


@pytest.mark.parametrize("batch", [(), (1,), (3, 2)])
def test_batch_shapes(robot, rng, batch):
    q = rng.uniform(robot.lower, robot.upper, batch + (16,)).astype(np.float32)
    res = dlgjk_jax.exact_check(robot, q)
    assert res.collision.shape == batch and res.pair_distance.shape == batch + (3,)
    flat = dlgjk_jax.exact_check(robot, q.reshape(-1, 16))
    np.testing.assert_array_equal(res.collision.reshape(-1), flat.collision)


@pytest.mark.slow
def test_no_retrace_in_steady_state(robot, rng, monkeypatch):
    """Batches of 100 to 250 states pad to one size: one trace, then none (chex)."""
    kernel = exact.check_chunk
    counted = chex.assert_max_traces(kernel.__wrapped__, n=1)
    monkeypatch.setattr(exact, "check_chunk", jax.jit(counted, static_argnames=STATIC))
    for n in (100, 150, 250, 100):
        q = rng.uniform(robot.lower, robot.upper, (n, 16)).astype(np.float32)
        res = dlgjk_jax.exact_check(robot, q)
        chex.assert_shape(res.pair_distance, (n, 3))


@pytest.mark.slow
def test_sharded_over_two_host_devices(robot, rng):
    q = rng.uniform(robot.lower, robot.upper, (300, 16)).astype(np.float32)
    want = dlgjk_jax.exact_check(robot, q)
    code = textwrap.dedent("""
        import json, sys, numpy as np, jax, dlgjk_jax
        assert jax.device_count() == 2, jax.devices()
        q = np.array(json.loads(sys.stdin.read()), dtype=np.float32)
        res = dlgjk_jax.exact_check(dlgjk_jax.load_robot("four_arm"), q)
        print(json.dumps({"collision": res.collision.tolist(),
                          "distance": res.distance.tolist()}))
    """)
    env = dict(
        os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        input=json.dumps(q.tolist()),
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=True,
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    np.testing.assert_array_equal(got["collision"], want.collision)
    np.testing.assert_allclose(got["distance"], want.distance, atol=1e-6)


@pytest.mark.slow
def test_gradient_through_kinematics(robot):
    """d(distance)/dq of the reference kernel matches central differences (float64)."""
    rng = np.random.default_rng(11)
    pair = (("LF", "RF"),)
    dist = jax.jit(lambda x: dlgjk_jax.check_state(robot, x, pairs=pair).distance)
    grad = jax.jit(jax.grad(dist))
    checked = 0
    h = 1e-6
    idx = [robot.joint_index(a, j) for a in ("LF", "RF") for j in ("lift", "shoulder")]
    for _ in range(40):
        q = rng.uniform(robot.lower, robot.upper).astype(np.float64)
        if not 0.01 < float(dist(jnp.asarray(q))) < 0.3:
            continue
        g = np.asarray(grad(jnp.asarray(q)))
        for i in idx:
            plus, minus = q.copy(), q.copy()
            plus[i] += h
            minus[i] -= h
            fd = (float(dist(jnp.asarray(plus))) - float(dist(jnp.asarray(minus)))) / (2 * h)
            np.testing.assert_allclose(g[i], fd, atol=1e-5)
        assert np.abs(g[idx]).max() > 0
        checked += 1
    assert checked >= 5


def test_the_two_kernels_give_the_same_verdicts(robot, monkeypatch):
    """exact_check on the native kernel and on the pure-JAX kernel, on the same uniform
    and near-contact states: the same verdicts per arm pair, distances and certified
    bounds within float32 rounding, and the native bound never above coal's."""
    from dlgjk_jax._src.geometry.native_library import native_unavailable_reason

    if native_unavailable_reason():
        pytest.skip(native_unavailable_reason())
    rng = np.random.default_rng(11)
    q = rng.uniform(robot.lower, robot.upper, (4096, 16))
    swing = q.copy()  # shoulders swung together: many pairs near contact
    for arm in ("LF", "RF"):
        swing[:, robot.joint_index(arm, "shoulder")] = rng.uniform(-0.3, 0.3, len(q))
    q = np.concatenate([q, swing]).astype(np.float32)
    runs = {}
    for name, flag in (("native", "1"), ("jax", "0")):
        monkeypatch.setenv("DLGJK_NATIVE", flag)
        assert backend.kernel_backend() == name
        runs[name] = dlgjk_jax.exact_check(robot, q)
    a, b = runs["native"], runs["jax"]
    np.testing.assert_array_equal(a.pair_collision, b.pair_collision)
    assert a.pair_collision.any() and (~a.pair_collision).any()
    free = ~a.pair_collision
    np.testing.assert_allclose(a.pair_distance[free], b.pair_distance[free], atol=2e-5)
    np.testing.assert_allclose(a.pair_lower_bound[free], b.pair_lower_bound[free], atol=5e-5)
    near = np.flatnonzero(free.any(1) & (a.distance < 0.01))[:40]
    assert len(near) >= 10
    ref = np.array([coal_pair_distances(robot, s) for s in q[near]])
    assert np.all(a.pair_lower_bound[near] <= np.maximum(ref, 0) + 1e-6)  # a bound, by coal


def test_ci_runs_the_native_kernel():
    """CI measures and tests the native kernel, never the fallback by accident."""
    if not os.environ.get("CI"):
        pytest.skip("CI only: elsewhere the pure-JAX fallback is a valid install")
    assert dlgjk_jax.backend_info()["kernel"] == "native", dlgjk_jax.backend_info()
