"""The float32 rounding of the grid coordinates (`threshold.coordinate_rounding_bound`),
judged in float64: on configurations placed where rounding matters (half a step
between grid points, at the limits and up to `LIMIT_TOLERANCE` beyond them), the grid
state the checkers' float32 rule picks is never farther from the configuration, in
collider-point motion beyond the half-step box, than the bound."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dlgjk_jax._src.checking.limits import LIMIT_TOLERANCE
from dlgjk_jax._src.learning import grids, reduction, threshold

N = 200_000


def _adversarial_q(robot, pair, rng) -> np.ndarray:
    """(N, n_joints) float64: the pair's lift difference and shoulders half a step
    from a grid value (within 1 um or urad), or at a limit up to the tolerance out."""
    grid = grids.dl_train_grid(robot, pair)
    la, sa, lb, sb = grid.joints
    q = np.tile(robot.lower + (robot.upper - robot.lower) / 2, (N, 1))
    lo, hi = robot.lower, robot.upper

    def place(joint, axis_lower, step, count, n):
        kind = rng.integers(0, 3, n)
        mid = (
            axis_lower + (rng.integers(0, count - 1, n) + 0.5) * step + rng.uniform(-1e-6, 1e-6, n)
        )
        out = np.where(kind == 1, hi[joint] + rng.uniform(0, LIMIT_TOLERANCE, n), mid)
        return np.where(kind == 2, lo[joint] - rng.uniform(0, LIMIT_TOLERANCE, n), out)

    h, ax_a, ax_b = grid.axes
    q[:, sa] = place(sa, ax_a.lower, ax_a.step, ax_a.count, N)
    q[:, sb] = place(sb, ax_b.lower, ax_b.step, ax_b.count, N)
    q[:, lb] = place(lb, lo[lb], robot.step[lb], grid.lift_counts[1], N)
    q[:, la] = q[:, lb] + place(la, h.lower, h.step, h.count, N)  # Hvalue half a step off
    tol = LIMIT_TOLERANCE
    # both lifts out at opposite limits: Hvalue up to two tolerances beyond the grid's ends
    out = rng.integers(0, 8, N) == 0
    up = rng.integers(0, 2, N).astype(bool)
    q[out & up, la] = hi[la] + rng.uniform(0, tol, (out & up).sum())
    q[out & up, lb] = lo[lb] - rng.uniform(0, tol, (out & up).sum())
    q[out & ~up, la] = lo[la] - rng.uniform(0, tol, (out & ~up).sum())
    q[out & ~up, lb] = hi[lb] + rng.uniform(0, tol, (out & ~up).sum())
    inside = (q[:, la] >= lo[la] - tol) & (q[:, la] <= hi[la] + tol)
    return q[inside]


def _picks(reduced32: np.ndarray, grid) -> dict[str, np.ndarray]:
    """(n, 3) grid indices the float32 rule picks: NumPy, jitted XLA, and with the
    reciprocal of the step (as XLA may rewrite the division)."""
    lower = np.array([a.lower for a in grid.axes], np.float32)
    step = np.array([a.step for a in grid.axes], np.float32)
    top = np.array([a.count - 1 for a in grid.axes], np.float32)
    per_state = jax.vmap(grids.nearest_grid_index, in_axes=(0, None, None, None))
    jitted = jax.jit(per_state)(jnp.asarray(reduced32), lower, step, top)  # as in vmap
    inverse = np.float32(1) / step
    return {
        "numpy": grids.nearest_grid_index(reduced32, lower, step, top),
        "jit": np.asarray(jitted),
        "reciprocal": np.clip(np.round((reduced32 - lower) * inverse), 0, top),
    }


@pytest.mark.parametrize("pair", ["LF-RF", "LF-LS"])
@pytest.mark.parametrize("given", ["float64", "float32"])
def test_picked_grid_state_within_the_rounding_bound(robot, rng, pair, given):
    grid = grids.dl_train_grid(robot, pair)
    la, sa, lb, sb = grid.joints
    q = _adversarial_q(robot, pair, rng)
    if given == "float32":
        q = q.astype(np.float32).astype(np.float64)  # the user's values are float32
    q32 = q.astype(np.float32)
    reduced32 = np.stack([q32[:, la] - q32[:, lb], q32[:, sa], q32[:, sb]], -1)
    exact = reduction.reduced_coordinates(robot, pair, q)  # float64 judge
    lower = np.array([a.lower for a in grid.axes])
    step = np.array([a.step for a in grid.axes])
    rho = np.array(
        [
            1.0,
            threshold.shoulder_radius(robot, grid.pair[0]),
            threshold.shoulder_radius(robot, grid.pair[1]),
        ]
    )
    bound = threshold.coordinate_rounding_bound(robot, grid)
    axes = threshold.coordinate_rounding_axes(robot, grid)
    for name, index in _picks(reduced32, grid).items():
        picked = lower + index.astype(np.float64) * step
        beyond = np.maximum(np.abs(exact - picked) - step / 2, 0.0)
        # the labels' configurations are float32 too (grids.PairGrid.configurations)
        flat = np.ravel_multi_index(index.astype(np.int64).T, grid.shape)
        c64 = grid.configurations(robot, flat, np.float64)
        c32 = grid.configurations(robot, flat, np.float32).astype(np.float64)
        label = np.abs(c32 - c64)
        per_axis = beyond + np.stack([label[:, la] + label[:, lb], label[:, sa], label[:, sb]], -1)
        assert (per_axis <= axes).all(), (name, per_axis.max(0), axes)  # each axis alone
        motion = per_axis @ rho
        assert motion.max() <= bound, (name, motion.max(), bound)
        # rounding does pick grid values beyond half a step: the bound is needed
        assert (beyond > 0).any(), name
