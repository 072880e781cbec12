"""Motor grids of an arm pair (paper section 4.2.1, Table 1): the Space-Col grid
`[lift_a, shoulder_a, lift_b, shoulder_b]`, the DL-Train grid `[Hvalue, shoulder_a,
shoulder_b]`, the one grid-rounding rule, and the sampled check of the reduction.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..checking.exact import exact_check, free_tolerance
from ..checking.limits import robot_home
from ..geometry.gjk_distance import RELATIVE_GAP_EPS
from ..robots.types import Robot
from .reduction import ReductionError, pair_joints


def nearest_grid_index(reduced, lower, step, top):
    """Index of the nearest grid point along each axis: the one grid rounding rule
    (certified models' inputs, the guard's NumPy twin, the lookup-table baseline).

    Args:
      reduced: (..., n_axes) coordinates (m, rad), NumPy or JAX.
      lower, step, top: (n_axes,) or broadcastable: first value, step and last index
        of each axis.

    Returns:
      (..., n_axes) rounded, clipped indices as floats of `reduced`'s dtype (round
      half to even), NumPy or JAX like `reduced`.
    """
    xp = np if isinstance(reduced, np.ndarray) else jnp
    return xp.clip(xp.round((reduced - lower) / step), 0, top)


def snap_to_axes(reduced, lower, step, top):
    """(..., n_axes) coordinates moved to the nearest grid point (`nearest_grid_index`)."""
    return lower + nearest_grid_index(reduced, lower, step, top) * step


@dataclasses.dataclass(frozen=True)
class Axis:
    """One grid axis: `count` values `lower + i * step`, i = 0 .. count - 1."""

    name: str
    """`"Hvalue"` or a joint name such as `"LF.shoulder"`."""
    lower: float
    """First value, metres or radians."""
    step: float
    """Motor step, metres or radians (> 0)."""
    count: int
    unit: str
    """`"m"` or `"rad"`."""

    def values(self, index) -> np.ndarray:
        """(...) float64 SI values of integer grid indices (...)."""
        return self.lower + np.asarray(index, np.float64) * self.step

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class PairGrid:
    """The motor grid of one arm pair, as integer indices (exact and compact).

    `kind="dl-train"`: axes `[Hvalue, shoulder_a, shoulder_b]` (the paper's DL-Train
    set, every distinct lift difference). `kind="space-col"`: the full four-joint grid
    `[lift_a, shoulder_a, lift_b, shoulder_b]` (the paper's Space-Col). States are
    numbered in C order over `shape`.
    """

    kind: str
    pair: tuple[str, str]
    axes: tuple[Axis, ...]
    joints: tuple[int, int, int, int]
    """Indices of `[lift_a, shoulder_a, lift_b, shoulder_b]` in the joint vector."""
    lift_counts: tuple[int, int]
    """Number of lift values of arm a and arm b."""

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(a.count for a in self.axes)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def indices(self, flat) -> np.ndarray:
        """(N, n_axes) int64 grid indices of flat state numbers (N,)."""
        return np.stack(np.unravel_index(np.asarray(flat, np.int64), self.shape), -1)

    def configurations(self, robot: Robot, flat, dtype=np.float32) -> np.ndarray:
        """(N, n_joints) configurations of flat state numbers (N,), SI units.

        DL-Train states use a representative lift pair with `lift_a - lift_b = Hvalue`:
        the lower of the two lifts at its first grid value. Joints outside the pair
        sit mid-range (they do not move the pair's colliders, see `dl_train_grid`).
        """
        idx = self.indices(flat)
        la, sa, lb, sb = self.joints
        q = np.tile(robot_home(robot, np.float64), (len(idx), 1))
        if self.kind == "dl-train":
            k = idx[:, 0] - (self.lift_counts[1] - 1)  # lift_a index - lift_b index
            i_b = np.maximum(0, -k)
            i_a = i_b + k
            shoulder_a, shoulder_b = idx[:, 1], idx[:, 2]
        else:
            i_a, shoulder_a, i_b, shoulder_b = idx.T
        q[:, la] = robot.lower[la] + i_a * robot.step[la]
        q[:, lb] = robot.lower[lb] + i_b * robot.step[lb]
        q[:, sa] = robot.lower[sa] + shoulder_a * robot.step[sa]
        q[:, sb] = robot.lower[sb] + shoulder_b * robot.step[sb]
        return q.astype(dtype)

    def reduced(self, flat) -> np.ndarray:
        """(N, 3) float64 `[Hvalue (m), shoulder_a (rad), shoulder_b (rad)]` of states."""
        idx = self.indices(flat)
        if self.kind == "dl-train":
            return np.stack([ax.values(idx[:, i]) for i, ax in enumerate(self.axes)], -1)
        lift_a, shoulder_a, lift_b, shoulder_b = (
            ax.values(idx[:, i]) for i, ax in enumerate(self.axes)
        )
        return np.stack([lift_a - lift_b, shoulder_a, shoulder_b], -1)

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "pair": "-".join(self.pair),
            "axes": [a.to_dict() for a in self.axes],
            "order": "C",
        }


def joint_axis(robot: Robot, joint: int) -> Axis:
    """The motor grid of one joint from the robot file's limits and step.

    Raises:
      ValueError: the step is not positive or does not divide the joint range.
    """
    name, lo, hi, step = (
        robot.joint_names[joint],
        robot.lower[joint],
        robot.upper[joint],
        robot.step[joint],
    )
    ratio = (hi - lo) / step if step > 0 else np.nan
    if not np.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-6:
        raise ValueError(
            f"{robot.source}: joint {name}: step {step:.6g} does not divide the range "
            f"[{lo:.6g}, {hi:.6g}] (SI units) into whole motor steps"
        )
    unit = "m" if robot.joint_types[joint] == "prismatic" else "rad"
    return Axis(
        name=name, lower=float(lo), step=float(step), count=int(round(ratio)) + 1, unit=unit
    )


def space_col_grid(robot: Robot, pair) -> PairGrid:
    """The paper's Space-Col grid `[lift_a, shoulder_a, lift_b, shoulder_b]` of a pair."""
    joints = pair_joints(robot, pair)
    axes = tuple(joint_axis(robot, j) for j in joints)
    return PairGrid(
        kind="space-col",
        pair=tuple(robot.pairs[robot.pair_index(pair)]),
        axes=axes,
        joints=joints,
        lift_counts=(axes[0].count, axes[2].count),
    )


def dl_train_grid(robot: Robot, pair) -> PairGrid:
    """The paper's DL-Train grid `[Hvalue, shoulder_a, shoulder_b]` of a pair.

    Every distinct lift difference: with lift grids `lo_a + i s` and `lo_b + j s`
    (the same step s), Hvalue takes the `n_a + n_b - 1` values
    `lo_a - hi_b + k s`. For `four_arm` that is 101 x 361 x 361 = 13,162,421 states.

    Raises:
      ValueError: the two lifts have different steps, or a collider moves with a
        joint other than lift and shoulder.
    """
    joints = pair_joints(robot, pair)
    lift_a, shoulder_a, lift_b, shoulder_b = (joint_axis(robot, j) for j in joints)
    if abs(lift_a.step - lift_b.step) > 1e-12:
        raise ValueError(
            f"{robot.source}: {lift_a.name} and {lift_b.name} have different steps "
            f"({lift_a.step:.6g} m, {lift_b.step:.6g} m): their differences form no grid"
        )
    hvalue = Axis(
        name="Hvalue",
        lower=lift_a.lower - (lift_b.lower + (lift_b.count - 1) * lift_b.step),
        step=lift_a.step,
        count=lift_a.count + lift_b.count - 1,
        unit="m",
    )
    return PairGrid(
        kind="dl-train",
        pair=tuple(robot.pairs[robot.pair_index(pair)]),
        axes=(hvalue, shoulder_a, shoulder_b),
        joints=joints,
        lift_counts=(lift_a.count, lift_b.count),
    )


REDUCTION_ATOL_M = 5e-5
"""Float32 distances of a Space-Col state and its DL-Train representative may differ
by this much (GJK tolerance and rounding of metre-scale poses); a lift axis tilted
by one degree gives millimetres over the lift stroke."""


class ReductionReport(NamedTuple):
    """What `check_reduction` measured (`._asdict()` for JSON)."""

    samples: int
    """Space-Col states compared with their DL-Train representatives."""
    seed: int
    max_abs_diff_m: float
    """Largest |distance difference|, metres."""
    max_diff_over_allowed: float
    """Largest difference over its allowance (<= 1 when the check passes)."""
    atol_m: float
    """Absolute allowance, metres (`REDUCTION_ATOL_M`)."""
    not_converged: int
    """States where one of the two GJK runs did not converge (verdicts not compared)."""


def check_reduction(
    robot: Robot, pair, *, samples: int = 100_000, seed: int = 0, chunk_size: int | None = None
) -> ReductionReport:
    """Verify the paper's lift-difference reduction on random Space-Col states.

    Each sampled state `[lift_a, shoulder_a, lift_b, shoulder_b]` is checked exactly
    (float32, as the datasets are) beside the DL-Train representative with the same
    Hvalue and shoulders;
    distances must agree within `REDUCTION_ATOL_M` plus twice GJK's relative gap
    criterion (1e-3 of the distance) and verdicts must agree wherever
    both GJK runs converged and the distance is not within that tolerance of contact.

    Args:
      robot: the robot.
      pair: the arm pair.
      samples: number of random Space-Col grid states.
      seed: seed of the sample.
      chunk_size: `exact_check` chunk (pass the dataset's to share its compilation).

    Returns:
      `ReductionReport`.

    Raises:
      ReductionError: the reduction fails; the message names the worst state.
    """

    space = space_col_grid(robot, pair)
    train = dl_train_grid(robot, pair)
    rng = np.random.default_rng(seed)
    flat = rng.integers(0, space.size, samples)
    idx = space.indices(flat)
    train_flat = np.ravel_multi_index(
        (idx[:, 0] - idx[:, 2] + space.lift_counts[1] - 1, idx[:, 1], idx[:, 3]), train.shape
    )
    opts = {"pairs": [space.pair]} | ({"chunk_size": chunk_size} if chunk_size else {})
    full = exact_check(robot, space.configurations(robot, flat), **opts)
    rep = exact_check(robot, train.configurations(robot, train_flat), **opts)
    diff = np.abs(full.distance - rep.distance)
    # GJK's distances are within its relative gap criterion (gjk.RELATIVE_GAP_EPS).
    rel = RELATIVE_GAP_EPS * float(np.finfo(np.float32).eps)
    allowed = REDUCTION_ATOL_M + 2 * rel * np.maximum(full.distance, rep.distance)
    near = np.minimum(full.distance, rep.distance) <= REDUCTION_ATOL_M + free_tolerance(np.float32)
    # A query that did not converge is reported as colliding (safe) whatever the
    # geometry, so verdicts are compared where both converged.
    both = full.converged & rep.converged
    bad = (diff > allowed) | ((full.collision != rep.collision) & ~near & both)
    if bad.any():
        worst = int(np.argmax(np.where(bad, diff, -1.0)))
        names = [a.name for a in space.axes]
        values = {
            n: round(float(ax.values(i)), 6)
            for n, ax, i in zip(names, space.axes, idx[worst], strict=True)
        }
        raise ReductionError(
            f"{robot.source}: pair {'-'.join(space.pair)}: states with equal Hvalue and "
            f"shoulders have different distances ({int(bad.sum())} of {samples} sampled "
            f"states; worst {full.distance[worst]:.6g} m vs {rep.distance[worst]:.6g} m at "
            f"{values}, SI units). The lift axes are not parallel, or something else moves "
            f"with the lifts: the DL-Train reduction does not apply to this robot"
        )
    return ReductionReport(
        samples=int(samples),
        seed=int(seed),
        max_abs_diff_m=float(diff.max()) if samples else 0.0,
        max_diff_over_allowed=float((diff / allowed).max()) if samples else 0.0,
        atol_m=REDUCTION_ATOL_M,
        not_converged=int((~both).sum()),
    )
