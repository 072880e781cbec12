"""How conservative the checker is against a robot's original geometry: the false-alarm
rate on uniform states, and the true clearance of states at the checker's own contact
boundary (`dlgjk bench urdf`).

Our colliders contain the URDF's shapes, so a "free" verdict holds for them; the price is
"collision" verdicts where the original shapes are apart. Two measures of that price,
both judged by Pinocchio + coal in float64 on the original geometry:

* uniform states: of those the original geometry calls free, the share we call
  colliding (the false-alarm rate);
* the checker's boundary: segments from a state we call free to one we call colliding,
  bisected on our own verdicts (`exact_collides`, all segments in one batch per round)
  to within `CONTACT_RAD`; at the colliding end, the original geometry's smallest
  distance is the true clearance the checker refused. Its median and upper percentiles
  say how close to the real meshes a motion may come before the checker stops it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..checking import verdicts
from ..robots.types import Robot

CONTACT_RAD = 1e-4
"""Bisection stops when a segment's largest joint step is below this (radians or m)."""


@dataclasses.dataclass(frozen=True)
class Conservativeness:
    """False alarms against the original geometry (lengths in metres)."""

    uniform_free_states: int
    """Uniform states the original geometry calls free."""
    false_alarm_fraction: float | None
    """Of those, the share we call colliding (None if there are none)."""
    boundary_states: int
    """States at the checker's own contact boundary (the colliding ends of bisections)."""
    boundary_clearance_m: tuple[float, ...]
    """Their true clearances by the original geometry, sorted (negative: it collides)."""
    boundary_false_free: int
    """The free ends of those bisections (within `CONTACT_RAD` of our boundary) that the
    original geometry finds colliding: false "free" verdicts; must be 0."""

    def percentile_m(self, p: float) -> float | None:
        """The p-th percentile of `boundary_clearance_m`, metres (None without states)."""
        if not self.boundary_clearance_m:
            return None
        return float(np.percentile(self.boundary_clearance_m, p))


def conservativeness(
    robot: Robot, original, q: np.ndarray, ours: np.ndarray, judged: np.ndarray, *,
    boundary: int = 200, seed: int = 0,
) -> Conservativeness:  # fmt: skip
    """The false-alarm rate and the boundary clearances (module docstring).

    Args:
      robot: the robot as loaded.
      original: a `judges.PinocchioReference(robot, geometry="original")`.
      q: (n, n_joints) float64 uniform states, SI units.
      ours: (n,) bool, our verdicts at `q` ("collision").
      judged: (n,) bool, the original geometry's verdicts at `q`.
      boundary: segments bisected to the checker's boundary (fewer where `q` has fewer
        free or colliding states).
      seed: picks the segments' ends.
    """
    free = ~judged
    alarm = float(np.mean(ours[free])) if free.any() else None
    rng = np.random.default_rng(seed)
    ends_free, ends_hit = q[~ours], q[ours]
    k = min(boundary, len(ends_free), len(ends_hit))
    clearance: tuple[float, ...] = ()
    false_free = 0
    if k:
        a = ends_free[rng.integers(len(ends_free), size=k)]
        b = ends_hit[rng.integers(len(ends_hit), size=k)]
        last_free, first_hit = bisect_to_boundary(robot, a, b)
        clearance = tuple(sorted(float(d) for d in original.distances(first_hit).min(1)))
        false_free = int(original.collides_any(last_free).sum())
    return Conservativeness(int(free.sum()), alarm, k, clearance, false_free)


def bisect_to_boundary(robot: Robot, free: np.ndarray, hit: np.ndarray):
    """((k, n_joints) states we call free, (k, n_joints) states we call colliding), each
    pair within `CONTACT_RAD` of each other, on the segments from the (k, n_joints)
    states `free` (ours: free) to `hit` (ours: colliding); one `exact_collides` call on
    all k midpoints per round."""
    free, hit = np.array(free, np.float64), np.array(hit, np.float64)
    while np.abs(hit - free).max() > CONTACT_RAD:
        mid = 0.5 * (free + hit)
        collides = np.asarray(verdicts.exact_collides(robot, mid.astype(np.float32)))
        hit = np.where(collides[:, None], mid, hit)
        free = np.where(collides[:, None], free, mid)
    return free, hit


def rows(figures: dict) -> list[tuple[str, str]]:
    """`dlgjk bench urdf`'s rows on the conservativeness, from `figures(c)`."""
    alarm = figures["false_alarm_fraction"]
    out = [(f"false alarms, of {figures['uniform_free_states']:,} states the original "
            "geometry calls free", "n/a" if alarm is None else f"{alarm:.1%}")]  # fmt: skip
    if figures["boundary_states"]:
        for name in ("p50", "p90", "p99", "max"):
            label = (f"true clearance at our boundary, {name} ({figures['boundary_states']} "
                     "states) (mm)")  # fmt: skip
            out.append((label, f"{1e3 * figures[f'boundary_clearance_{name}_m']:.2f}"))
        out.append(("free states at our boundary the original geometry finds colliding "
                    "(must be 0)", f"{figures['boundary_false_free']}"))  # fmt: skip
    return out


def figures(c: Conservativeness) -> dict:
    """The figures of `c` under the names `dlgjk bench urdf` reports them by."""
    return {
        "uniform_free_states": c.uniform_free_states,
        "false_alarm_fraction": c.false_alarm_fraction,
        "boundary_states": c.boundary_states,
        **{f"boundary_clearance_p{p}_m": c.percentile_m(p) for p in (50, 90, 99)},
        "boundary_clearance_max_m": c.boundary_clearance_m[-1] if c.boundary_clearance_m else None,
        "boundary_false_free": c.boundary_false_free,
    }
