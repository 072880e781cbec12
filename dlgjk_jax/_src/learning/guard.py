"""The real-time guard: one command at a time (the paper's 50 Hz control mode).

With the native kernel, a command is one direct C call (`state_check.StateCheck.
guard_step`): the first level (grid rounding by the rule of `snap_to_grid`, the
pairs' DLNets) and, for the pairs at risk, the exact step. Elsewhere the first level
runs in NumPy (`_BlockNetwork`: the pairs' DLNets as one block-diagonal network) and
only at-risk commands make one jitted call (`guard_exact`). Each model's K covers
any float32 evaluation order of its network (`threshold.rounding_slack`), so both
first levels are certified.
"""

from __future__ import annotations

import functools
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..checking import state_check
from ..checking.backend import kernel_backend
from ..checking.colliders import (
    collider_poses,
    grouped_tables,
    pair_tables,
    sphere_bounds,
    used_colliders,
)
from ..checking.exact import free_tolerance
from ..checking.limits import (
    invalid_values,
    robot_home,
    validate_q,
    within_limits,
    wrap_continuous,
)
from ..geometry.gjk_distance import DEFAULT_ITERATIONS, constants, init, step
from ..geometry.grouped import grouped_check
from ..robots.types import Robot, joint_dtype
from .cascade import DLGJK
from .dlnet import dense_layers, flat_parameters
from .grids import snap_to_axes
from .model_file import PairModel, grid_axes
from .reduction import pair_joints


class Guard:
    """Real-time gate for one command at a time (the paper's 50 Hz control mode).

    `allow(q)` validates the command, then runs the first level and, only when some
    pair is at risk, the exact step: forward kinematics and GJK in check mode over the
    collider pairs of the at-risk arm pairs that the sphere-and-capsule bound does not
    certify. With the native kernel both are one direct C call (`checking.
    state_check`, no JAX dispatch); elsewhere the first level runs in NumPy (the
    DLNets as one block-diagonal network) and the exact step is one jitted call of
    `guard_exact`. Verdicts equal `DLGJK.check`'s (the same certified
    models, the same certified sphere-and-capsule bound and GJK rule as
    `exact_check`).

    In a loop that sleeps between commands, the first command after each sleep runs
    with cold caches (hundreds of microseconds where it takes tens warm). Waking about
    2 ms early and calling `allow` on the previous command, dropping its verdict,
    brings the tables back (`dlgjk bench guard --soak 60 --wait warm` measures it).
    """

    def __init__(self, robot: Robot, models: Sequence[PairModel], *, trust: str = "certified"):
        """Args:
        robot: the robot the models were trained for.
        models: one `PairModel` per arm pair of the robot.
        trust: as `DLGJK`'s (`"grid-only"` sets `certified` False).
        """
        self._cascade = DLGJK(robot, models, trust=trust)
        self.robot = robot
        self.certified = self._cascade.certified
        """Every True of `allow` holds for the command as given (see `DLGJK`)."""
        pairs, models = self._cascade.pairs, self._cascade.models
        # a scene's pairs have no model: after the modelled ones, at risk in every command
        modelled = tuple(p for p in pairs if p not in self._cascade.exact_pairs)
        pairs = modelled + self._cascade.exact_pairs
        self._direct = None  # the native guard step: first level and exact step in C
        # exact_step: which exact step runs, the direct native call or `guard_exact`
        if kernel_backend() == "native" and state_check.available():
            direct = state_check.StateCheck(
                robot, pairs, first_level=first_level_tables(robot, modelled, models)
            )

            def exact(q, risk):  # one C call, no JAX dispatch; guard_exact's limit rule
                return direct.collides(q, risk) or bool(invalid_values(robot, q).any())

            self._direct, self._first, self._kernel = direct, direct.at_risk, exact
            self.exact_step = "native (one direct call, with the first level)"
        else:
            network, always = (
                _BlockNetwork(robot, modelled, models),
                np.ones(len(pairs) - len(modelled), bool),
            )
            self._first = lambda q: np.concatenate([network(q), always])
            kernel = functools.partial(guard_exact, robot, pairs)
            example = (jnp.zeros(robot.n_joints, jnp.float32), jnp.ones(len(pairs), bool))
            self._kernel = jax.jit(kernel).lower(*example).compile()
            self.exact_step = f"jitted guard_exact ({kernel_backend()} kernel)"
        self.pairs = pairs
        """The checked pairs in the order of `at_risk`: the modelled ones, then a scene's."""
        self._kernel(robot_home(robot, np.float32), np.ones(len(pairs), bool))  # warm-up

    @classmethod
    def pretrained(cls, robot: Robot) -> "Guard":
        return cls(robot, DLGJK.pretrained(robot).models)

    def at_risk(self, q) -> np.ndarray:
        """(n_pairs,) bool, the first level's verdict for one valid (n_joints,) command,
        in the order of `pairs` (a scene's pairs, without a model, are always at risk)."""
        return self._first(wrap_continuous(self.robot, np.asarray(q)).astype(np.float32))

    def allow(self, q, *, on_invalid: str = "raise") -> bool:
        """Whether one command may be sent: True only if no arm pair collides.

        Args:
          q: (n_joints,) joint values, SI units (continuous joints wrapped in float64
            and limits checked before the float32 cast, as `validate_q` does).
          on_invalid: `"raise"` (ValueError for NaN, infinite, out-of-limit or
            wrongly shaped input) or `"collision"` (such input is refused: False).
        """
        arr = np.asarray(q)
        if arr.shape != (self.robot.n_joints,):
            raise ValueError(f"q must have shape ({self.robot.n_joints},), got {arr.shape}")
        arr = arr.astype(joint_dtype(arr.dtype), copy=False)  # refuses complex q
        arr = wrap_continuous(self.robot, arr)  # q itself where no joint is continuous
        if self._direct is not None and arr.dtype.itemsize <= 8:  # one C call: limits,
            # first level, exact step (float16/32/64: exact in float64; wider: NumPy)
            step = self._direct.guard_step(np.asarray(arr, np.float64, order="C"), arr.dtype)
            if step != state_check.GUARD_INVALID:
                return step <= state_check.GUARD_CERTIFIED_FREE
        if invalid_values(self.robot, arr).any():  # validate_q's rule, in q's precision
            if on_invalid == "collision":
                return False
            validate_q(self.robot, arr[None])  # raises, naming the joint
        arr = arr.astype(np.float32)
        risk = self._first(arr)
        if not risk.any():
            return True  # DLNet: no risk for any pair (certified)
        return not bool(self._kernel(arr, risk))  # arr: a fresh contiguous float32 copy


def first_level_tables(robot: Robot, pairs, models: Sequence[PairModel]):
    """The pairs' first level as `state_check.FirstLevelTables` (the C entry's tables),
    from the same per-pair arrays as `_BlockNetwork`."""
    t = _first_level_arrays(robot, pairs, models)
    layers = [dense_layers(m.params) for m in models]
    flat = [np.asarray(flat_parameters(m.params)) for m in models]
    widths = [[ls[0][0].shape[0], *(k.shape[1] for k, _ in ls)] for ls in layers]
    if len({len(w) for w in widths}) != 1:
        raise ValueError("the pairs' DLNets must have the same number of layers")
    return state_check.FirstLevelTables(
        joints=np.ascontiguousarray(t["joints"], np.int32),
        grid=np.ascontiguousarray(
            np.stack([t["lower"], t["step"], t["top"], t["center"], t["half"]], 1), np.float32
        ),
        rounded=np.ascontiguousarray(t["rounded"], np.bool_),
        params=np.ascontiguousarray(np.concatenate(flat), np.float32),
        param_offset=np.cumsum([0] + [len(f) for f in flat[:-1]]).astype(np.int64),
        widths=np.ascontiguousarray(widths, np.int32),
        logit_k=np.ascontiguousarray(t["logit_k"], np.float64),
    )


def _first_level_arrays(robot: Robot, pairs, models: Sequence[PairModel]) -> dict:
    """Per pair: joints (P, 4) la, sa, lb, sb; lower, step, top, center, half (P, 3)
    float32; rounded (P,) bool; logit_k (P,) float64."""
    f32 = np.float32
    axes = [grid_axes(m) for m in models]  # (lower, step, top) per pair
    lower, step, top = (np.array([a[k] for a in axes], f32) for k in range(3))
    return {
        "joints": np.array([pair_joints(robot, p) for p in pairs]),
        "lower": lower,
        "step": step,
        "top": top,
        "center": np.array([m.normaliser.center for m in models], f32),
        "half": np.array([m.normaliser.half_range for m in models], f32),
        "rounded": np.array([m.rounded for m in models]),
        "logit_k": np.array([m.logit_k for m in models]),
    }


class _BlockNetwork:
    """The first level of all pairs for one float32 state, in NumPy (Algorithm 1,
    steps 2-4): reduced coordinates, grid rounding (certified models), normalisation,
    and the pairs' DLNets as one network with block-diagonal layers. The guard's first
    level where the native kernel is not built (its twin in C: `first_level_tables`)."""

    def __init__(self, robot: Robot, pairs, models: Sequence[PairModel]):
        t = _first_level_arrays(robot, pairs, models)
        self.la, self.sa, self.lb, self.sb = t["joints"].T
        self.lower, self.step, self.top = t["lower"], t["step"], t["top"]
        self.rounded = t["rounded"][:, None]
        self.center, self.half, self.logit_k = t["center"], t["half"], t["logit_k"]
        f32 = np.float32
        per_model = [dense_layers(m.params) for m in models]
        if len({len(layers) for layers in per_model}) != 1:
            raise ValueError("the pairs' DLNets must have the same number of layers")
        self.layers = []
        for i in range(len(per_model[0])):
            blocks = [layers[i] for layers in per_model]
            w = np.zeros((sum(k.shape[0] for k, _ in blocks), sum(k.shape[1] for k, _ in blocks)))
            r = c = 0
            for k, _ in blocks:
                w[r : r + k.shape[0], c : c + k.shape[1]] = k
                r, c = r + k.shape[0], c + k.shape[1]
            bias = np.concatenate([np.asarray(b) for _, b in blocks])
            self.layers.append((w.astype(f32), bias.astype(f32)))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """(n_joints,) float32 -> (n_pairs,) bool at risk (NaN logits are at risk)."""
        reduced = np.stack([q[self.la] - q[self.lb], q[self.sa], q[self.sb]], -1)
        snapped = snap_to_axes(reduced, self.lower, self.step, self.top)  # the jitted rule
        x = ((np.where(self.rounded, snapped, reduced) - self.center) / self.half).reshape(-1)
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = np.maximum(x, 0)
        return ~(x > self.logit_k)


def guard_exact(
    robot: Robot, pairs, q: jax.Array, risk: jax.Array, backend: str | None = None
) -> jax.Array:
    """() bool: some at-risk pair collides at the (n_joints,) float32 command `q`.

    `backend` (static) is `exact.kernel_backend()` by default: `"native"` runs two
    custom calls, the colliders' poses (`kinematics.link_poses`) and the fused check of
    the at-risk arm pairs in check mode (`geometry.grouped.grouped_check`: the same
    bound and GJK rule, each query stopping once its separation is certified, the
    command stopping at its first pair not certified free); `"jax"` the lane loop below.

    Collider pair k is checked only if its arm pair is at risk (`risk`, (n_pairs,)
    bool) and its sphere/capsule lower bound is <= `free_tolerance` (otherwise the
    bound certifies it free, as in `exact_check`); unneeded lanes get two separated
    single points, which converge in one GJK iteration. All lanes iterate in one
    loop (`gjk.step`, the per-lane rule of `gjk`), which stops as soon as one needed
    lane is done and not certified free: the command is refused whatever the other
    lanes give, so a colliding command costs the iterations of its fastest overlap.
    """
    col_a, col_b, owner, _ = pair_tables(robot, pairs)
    if (backend or kernel_backend()) == "native":
        used = used_colliders(robot, pairs)
        static = grouped_tables(robot, used, q.dtype)
        rot, trans = collider_poses(robot, q, used, backend="native")
        res = grouped_check(
            *static, rot, trans, col_a, col_b, owner,
            risk, check_only=True, free_tolerance=free_tolerance(q.dtype), backend="native",
        )  # fmt: skip
        return jnp.any(res.collide) | ~within_limits(robot, q)
    points, sphere_lower, _ = sphere_bounds(robot, pairs, q)
    need = risk[owner] & ~(sphere_lower > free_tolerance(q.dtype))
    far = jnp.zeros_like(points[0]).at[:, 0].set(1.0)
    pa = jnp.where(need[:, None, None], points[col_a], jnp.zeros_like(far))
    pb = jnp.where(need[:, None, None], points[col_b], far)
    a, b, tol = jax.vmap(lambda x, y: constants(x, y, None))(pa, pb)

    def free(st):  # `finish`'s rule on the loop state (the points are finite here)
        return st.converged & ~st.overlap & (st.lower > free_tolerance(q.dtype))

    def cond(carry):
        i, st = carry
        refused = need & st.done & ~free(st)
        return (i < DEFAULT_ITERATIONS) & jnp.any(~st.done) & ~jnp.any(refused)

    def body(carry):
        i, st = carry
        new = jax.vmap(step)(a, b, st, tol)
        return i + 1, jax.tree.map(lambda n, o: jnp.where(_lanes(st.done, n), o, n), new, st)

    _, st = jax.lax.while_loop(cond, body, (jnp.int32(0), jax.vmap(init)(a, b)))
    return jnp.any(need & ~free(st)) | ~within_limits(robot, q)


def _lanes(done: jax.Array, x: jax.Array) -> jax.Array:
    """(n,) lane mask broadcast against a (n, ...) loop-state leaf."""
    return done.reshape(done.shape + (1,) * (x.ndim - 1))
