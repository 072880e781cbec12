"""The threshold K of DLNet's verdict, its margin, and the GJK-call rate.

Paper section 4.3: a state is judged "no risk" when `p_free > K` (OutDL > K); K is
acceptable when every grid state judged "no risk" is truly free (Fig. 14 searches
it by bisection). The smallest acceptable K is exactly the largest `p_free` over
the states that are not free, `K_min`; the fraction of states sent to GJK is
`P(K) = mean(p_free <= K)`, bounded below by `P_unsafe`, the fraction of states
that are not free (Tables 5-7: P = 2.3 / 3.5 / 3.4 %).

Thresholds are applied to the network's logit (sigmoid is monotone), which keeps
resolution where p_free is within float32 rounding of 1.

Certified margin (beyond the paper, the default). The paper's guarantee holds on
grid states only. Let `q` be any configuration within the joint limits and `g`
the grid state nearest to its reduced coordinates. Relative to arm b, arm a's
colliders differ between q and g by a translation along the lift axis of at most
half a lift step (|Hvalue - Hvalue_g| <= s_lift / 2) and by rotations about the
two shoulder axes of at most half a shoulder step each. A point at distance rho
from a rotation axis moves by at most rho * angle (chord <= arc), and a convex
hull's points are no farther from the axis than its farthest vertex, so no
collider point moves by more than

    delta = s_lift / 2 + (rho_a * s_shoulder_a + rho_b * s_shoulder_b) / 2,

rho_x being the largest distance of arm x's shoulder-moved collider vertices from
its shoulder axis. Distances are 1-Lipschitz under such motions, so
`distance(q) >= distance(g) - delta`. Labelling a grid state free only when its
distance exceeds delta, and evaluating the network at `g`, makes "no risk" imply
"free" for every configuration, not only for grid states.

Float32 rounding of the coordinates (`coordinate_rounding_bound`, added to delta).
The grid state the checkers pick is computed in float32: q is cast to float32 (when
given in float64), `Hvalue = q[lift_a] - q[lift_b]`, then `round((r - lower) / step)`
by `grids.nearest_grid_index` (or with `* (1 / step)`, as XLA may write it), and a
joint value may lie `limits.LIMIT_TOLERANCE` beyond its limit, where clipping picks
the last grid point. Each rounding of a value v errs by at most u |v| (u = 2^-24), so
along an axis of first value L whose coordinates stay within |r| <= R,

    |r* - g| <= step / 2 + e + o,  e = e_r + u |L| + 6 u (R + |L|),

where r* is the exact coordinate of the configuration as given, g the picked grid
value, e_r the error of r (cast: u per joint value; the lift difference: u R more),
u |L| the rounding of L, and 6 u (R + |L|) the subtraction and the division (with
the rounding of step and of its reciprocal). o is how far the checked range reaches
beyond the grid's ends: the tolerance, the float32 rounding of the limits (3 u |q|)
and any part of the joint range the grid does not cover. The labels are computed at
the float32 configuration of each grid state, so their coordinates err by u |q| more.
The coordinate errors move collider points by e_H + rho_a e_a + rho_b e_b (the
lift-difference and shoulder terms as for delta); first-order terms in u, inflated
by 1 % and by `MARGIN_ATOL_M`. For `four_arm` this is 2.79 um.

Float32 rounding (the rounding slack, grid models). K_min is the largest unsafe logit
as training's evaluation computed it, in float32 and in one summation order. Every
other path (the native kernel, XLA's batched dots, the guard's NumPy twin, another
BLAS) rounds differently, so an unsafe state could land above K_min there. The
threshold therefore sits a proven slack above it. Let N(x*) be the network in exact
arithmetic at the exact normalised grid point x*, and L(x) a float32 evaluation of
it, in any order of the sums, with or without fused multiply-adds:

- Inputs. Every path computes a grid state's input by the grid rule in float32
  (`grids.snap_to_axes`, then `dlnet.Normaliser`), or in float64 and then rounds.
  With u = 2^-24, M = |lower| + top * step and |x*| <= 1, the float32 rule gives
  |x - x*| <= 4u (M + |c|) / h + 4u per axis (c, h: the normaliser's centre and half
  range, checked on load to be the grid's; three roundings for the grid value, up to
  four for the normalisation, XLA writing x / h as x * fl(1 / h), each relative u).
  `grid_input_error` doubles it. Paper-mode models see unrounded coordinates, for
  which this input bound is not proven; their "no risk" is trusted on grid states
  only (`trust="grid-only"`).
- A layer z = W a + b: a sum of n + 1 terms (n products and the bias) in any order
  is within gamma_{n+1} (|W| |a| + |b|) of the exact sum of the same terms,
  gamma_k = k u / (1 - k u) (Higham, Accuracy and Stability of Numerical Algorithms,
  2nd ed., eq. 3.5 and Lemma 3.1; a fused multiply-add only rounds less). Terms that
  are exactly zero, such as the guard's block-diagonal weights, add no rounding.
  ReLU is exact and 1-Lipschitz. With e the bound on the layer's input error and |a|
  the exact magnitudes, the output's error is at most
      gamma_{n+1} (|W| (|a| + e) + |b|) + |W| e + (n + 1)(1 + sum|W|) 2^-125,
  the last term for results below the normal range.
- So |L(x) - N(x*)| <= E(x*), `logit_error_bound`, evaluated in float64 and inflated
  by `BOUND_INFLATION`.

An unsafe grid state g has L_train(g) <= K_min, so N(x*_g) <= K_min + E(g), and any
path gives L(g) <= K_min + 2 E(g). `rounding_slack` is 2 max E over the states with
N <= K_min + E (a superset of the unsafe ones, found without labels), and the
threshold is K_min + that slack: no float32 evaluation of the network, in any order,
lifts an unsafe grid state above it. The slack is ~0.01 to 0.2 in logit, which moves
P by less than 0.1 point.
"""

from __future__ import annotations

import numpy as np

from ..checking.limits import LIMIT_TOLERANCE
from ..robots.kinematics import motion_bounds
from ..robots.types import Robot

MARGIN_ATOL_M = 1e-9
"""A certified model's stored margin may fall this far short of the margin recomputed
now (float rounding of the motion bound, 0.1 nm seen); `coordinate_rounding_bound`
adds it, so the shortfall stays covered."""
GATE_SLACK_LOGIT = 1e-3
"""Sampled models' threshold sits this far above their largest unsafe logit (their
bound is statistical; grid models use the proven `rounding_slack` instead)."""
UNIT_ROUNDOFF_F32 = 2.0**-24
"""u of IEEE float32, round to nearest."""
FLUSH_F32 = 2.0**-125
"""Absolute error allowed per rounded operation below float32's normal range (twice
its smallest normal, so flush-to-zero and denormals-are-zero are covered)."""
BOUND_INFLATION = 1e-6
"""Relative inflation of the float64 evaluation of the error bound, which covers that
evaluation's own rounding (~1e-14 relative) many times over."""


def shoulder_radius(robot: Robot, arm: str) -> float:
    """Largest distance (m) of the arm's shoulder-moved collider vertices from its
    shoulder axis, at any configuration (`kinematics.motion_bounds` of the shoulder)."""
    return float(motion_bounds(robot)[robot.joint_index(arm, "shoulder")])


def certified_margin(robot: Robot, grid) -> float:
    """delta (m) of the module docstring for a DL-Train grid (`grids.PairGrid`),
    `coordinate_rounding_bound` included."""
    arm_a, arm_b = grid.pair
    h, sa, sb = grid.axes
    rho_a, rho_b = shoulder_radius(robot, arm_a), shoulder_radius(robot, arm_b)
    half_steps = h.step / 2 + (rho_a * sa.step + rho_b * sb.step) / 2
    return half_steps + coordinate_rounding_bound(robot, grid)


def coordinate_rounding_bound(robot: Robot, grid) -> float:
    """How far (m) float32 rounding of the coordinates can move a collider point
    beyond the half-step box of delta (module docstring), for a DL-Train grid.

    Args:
      robot: the robot; its checked range (`Robot.sample_range`) bounds |q|.
      grid: the pair's DL-Train `grids.PairGrid`.

    Returns:
      e_H + rho_a e_a + rho_b e_b (`coordinate_rounding_axes`), in metres, plus
      `MARGIN_ATOL_M`.
    """
    e_h, e_a, e_b = coordinate_rounding_axes(robot, grid)
    rho_a, rho_b = shoulder_radius(robot, grid.pair[0]), shoulder_radius(robot, grid.pair[1])
    return float(e_h + rho_a * e_a + rho_b * e_b) + MARGIN_ATOL_M


def coordinate_rounding_axes(robot: Robot, grid) -> np.ndarray:
    """(3,) e of the module docstring per axis of a DL-Train grid: how far beyond half
    a step from the exact coordinate the float32 rule's grid value can lie, the labels'
    rounding included, `[Hvalue (m), shoulder_a (rad), shoulder_b (rad)]`, inflated by 1 %.
    """
    u, tol = UNIT_ROUNDOFF_F32, LIMIT_TOLERANCE
    low, high = robot.sample_range
    la, sa, lb, sb = grid.joints
    counts = {la: grid.lift_counts[0], lb: grid.lift_counts[1]}
    counts.update({sa: grid.axes[1].count, sb: grid.axes[2].count})
    size = {j: (max(abs(low[j]), abs(high[j])) + tol) * (1 + 4 * u) for j in counts}
    reach = {  # how far the checked range extends beyond the grid's ends
        j: max(high[j] - (robot.lower[j] + (n - 1) * robot.step[j]), robot.lower[j] - low[j], 0.0)
        + tol
        + 3 * u * size[j]
        for j, n in counts.items()
    }

    def axis(lower: float, joints: tuple[int, ...]) -> float:
        r_max = sum(size[j] for j in joints)
        e_r = u * r_max + (u * r_max if len(joints) == 2 else 0.0)  # casts, difference
        e = e_r + u * abs(lower) + 6 * u * (r_max + abs(lower)) * (1 + 2 * u)
        return e + sum(reach[j] for j in joints) + u * r_max  # + the labels' rounding

    h, ax_a, ax_b = grid.axes
    e = [axis(h.lower, (la, lb)), axis(ax_a.lower, (sa,)), axis(ax_b.lower, (sb,))]
    return 1.01 * np.array(e)


def select_threshold(logits: np.ndarray, free: np.ndarray, slack=None) -> dict:
    """K_min and the default K from network logits over the grid.

    Args:
      logits: (N,) float32 logits of p_free over all grid states.
      free: (N,) bool, the target label (free, with margin in certified mode).
      slack: how far K sits above K_min, in logit: a callable of K_min (grid models:
        `rounding_slack` bound to the network and grid), or None for
        `GATE_SLACK_LOGIT`.

    Returns:
      dict with `logit_k_min` (largest unsafe logit), `k_min` (= sigmoid of it),
      `logit_k` (chosen: K_min + the slack), `k`, `p` (GJK-call rate at K),
      `p_unsafe` (fraction not free) and, with a callable `slack`, `rounding_slack`.
    """
    logits = np.asarray(logits, np.float64)
    unsafe = ~np.asarray(free)
    logit_k_min = float(logits[unsafe].max()) if unsafe.any() else -np.inf
    extra = {} if slack is None else {"rounding_slack": float(slack(logit_k_min))}
    logit_k = logit_k_min + extra.get("rounding_slack", GATE_SLACK_LOGIT)
    return {
        "logit_k_min": logit_k_min,
        "k_min": float(_sigmoid(logit_k_min)),
        "logit_k": logit_k,
        "k": float(_sigmoid(logit_k)),
        "p": float(np.mean(logits <= logit_k)),
        "p_unsafe": float(np.mean(unsafe)),
        **extra,
    }


def grid_input_error(lower, step, top, center, half_range) -> np.ndarray:
    """(n_axes,) bound on |x - x*| of a grid state's float32 network input (module
    docstring, doubled): lower, step, top (last index), center, half_range per axis."""
    lower, step, top, center, half = (
        np.asarray(v, np.float64) for v in (lower, step, top, center, half_range)
    )
    u = UNIT_ROUNDOFF_F32
    reach = np.abs(lower) + top * step
    return 8 * u * (reach + np.abs(center)) / half + 8 * u


def logit_error_bound(layers, x: np.ndarray, input_error) -> tuple[np.ndarray, np.ndarray]:
    """E(x*) of the module docstring and the network's float64 logits.

    Args:
      layers: [(kernel (n_in, n_out), bias (n_out,)), ...] float32 (`dlnet.dense_layers`).
      x: (N, n_in) exact (float64) normalised inputs x*.
      input_error: (n_in,) bound on how far a path's float32 input may be from x*.

    Returns:
      (E, logits): (N,) float64 bound on |float32 logit - exact logit| for any
      evaluation order, and (N,) float64 logits (within 1e-9 of the exact ones).
    """
    u = UNIT_ROUNDOFF_F32
    a = np.asarray(x, np.float64)
    err = np.broadcast_to(np.asarray(input_error, np.float64), a.shape)
    for i, (kernel, bias) in enumerate(layers):
        w, b = np.asarray(kernel, np.float64), np.asarray(bias, np.float64)
        n = w.shape[0]
        gamma = (n + 1) * u / (1 - (n + 1) * u)
        abs_w = np.abs(w)
        tiny = (n + 1) * (1 + abs_w.sum(0)) * FLUSH_F32
        err = gamma * ((np.abs(a) + err) @ abs_w + np.abs(b)) + err @ abs_w + tiny
        z = a @ w + b
        a = np.maximum(z, 0) if i < len(layers) - 1 else z
    return err[:, 0] * (1 + BOUND_INFLATION) + 1e-9, a[:, 0]


def rounding_slack(
    layers, lower, step, top, center, half_range, logit_k_min: float, chunk: int = 1 << 14
) -> float:
    """The proven slack of K above K_min (module docstring), in logit, over a whole
    grid: 2 max E(g) over the grid states g with N(g) <= K_min + E(g).

    Args:
      layers: the network's float32 `(kernel, bias)` pairs.
      lower, step, top: (n_axes,) the grid's first values, steps and last indices.
      center, half_range: (n_axes,) the normaliser.
      logit_k_min: the largest unsafe logit (-inf: no unsafe state, slack 0).
      chunk: grid states per float64 pass.
    """
    if not np.isfinite(logit_k_min):
        return 0.0
    lower, step, center, half = (
        np.asarray(v, np.float64) for v in (lower, step, center, half_range)
    )
    shape = tuple(int(t) + 1 for t in np.asarray(top))
    error = grid_input_error(lower, step, np.asarray(top, np.float64), center, half)
    worst = 0.0
    for start in range(0, int(np.prod(shape)), chunk):
        flat = np.arange(start, min(start + chunk, int(np.prod(shape))))
        idx = np.stack(np.unravel_index(flat, shape), -1)
        bound, logits = logit_error_bound(layers, (lower + idx * step - center) / half, error)
        near = logits <= logit_k_min + bound
        if near.any():
            worst = max(worst, float(bound[near].max()))
    return 2 * worst


def k_is_safe(logits: np.ndarray, free: np.ndarray, logit_k: float) -> bool:
    """The paper's predicate (Fig. 14): every state with OutDL > K is free."""
    return bool(np.all(np.asarray(free)[np.asarray(logits) > logit_k]))


def bisect_k_min(logits: np.ndarray, free: np.ndarray, *, tol: float = 1e-6) -> float:
    """The paper's Fig. 14 search: bisection on the logit for the smallest safe K.

    Returns the logit of the found K (within `tol` above the exact K_min).
    """
    lo, hi = float(np.min(logits)) - 1.0, float(np.max(logits)) + 1.0
    if not k_is_safe(logits, free, lo):
        while hi - lo > tol:
            mid = (lo + hi) / 2
            if k_is_safe(logits, free, mid):
                hi = mid
            else:
                lo = mid
        return hi
    return lo


def gate_curve(logits, free, distance, ks=None) -> dict:
    """P against K and the detection distance against K (the paper's Fig. 15).

    The detection distance at K is the smallest exact distance among the states
    judged "no risk": every state closer than it goes to GJK.

    Args:
      logits: (N,) logits over the grid; free: (N,) labels; distance: (N,) metres.
      ks: thresholds on p_free (default: 50 values from K_min towards 1).

    Returns:
      dict of lists `k`, `p`, `detection_distance_m`.
    """
    logits = np.asarray(logits, np.float64)
    distance = np.asarray(distance, np.float64)
    order = np.argsort(logits)
    sorted_logits = logits[order]
    # suffix minimum of distance over states with logit above each position
    suffix_min = np.minimum.accumulate(distance[order][::-1])[::-1]
    sel = select_threshold(logits, free)
    if ks is None:
        lk = np.linspace(sel["logit_k"], max(sel["logit_k"], sorted_logits[-1]), 50)
    else:
        ks = np.clip(np.asarray(ks, np.float64), 1e-12, 1 - 1e-12)
        lk = np.log(ks) - np.log1p(-ks)
    pos = np.searchsorted(sorted_logits, lk, side="right")  # first index with logit > lk
    p = pos / len(logits)
    det = np.where(pos < len(logits), suffix_min[np.minimum(pos, len(logits) - 1)], np.inf)
    return {
        "k": [float(_sigmoid(v)) for v in lk],
        "p": p.tolist(),
        "detection_distance_m": det.tolist(),
    }


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-np.asarray(z, np.float64)))
