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
"""

from __future__ import annotations

import numpy as np

from ..robots.kinematics import motion_bounds
from ..robots.types import Robot

ROUNDING_SLACK_M = 1e-6
"""Added to delta: float32 rounding of the reduced coordinates may pick a grid
neighbour slightly more than half a step away (micrometres at metre scale)."""
GATE_SLACK_LOGIT = 1e-3
"""The chosen threshold sits this far above the largest unsafe logit, so that float
reassociation between evaluation paths (batched JAX, single-state NumPy) cannot
move an unsafe state across it (observed differences are ~1e-6)."""


def shoulder_radius(robot: Robot, arm: str) -> float:
    """Largest distance (m) of the arm's shoulder-moved collider vertices from its
    shoulder axis, at any configuration (`kinematics.motion_bounds` of the shoulder)."""
    return float(motion_bounds(robot)[robot.joint_index(arm, "shoulder")])


def certified_margin(robot: Robot, grid) -> float:
    """delta (m) of the module docstring for a DL-Train grid."""
    arm_a, arm_b = grid.pair
    h, sa, sb = grid.axes
    rho_a, rho_b = shoulder_radius(robot, arm_a), shoulder_radius(robot, arm_b)
    return h.step / 2 + (rho_a * sa.step + rho_b * sb.step) / 2 + ROUNDING_SLACK_M


def select_threshold(logits: np.ndarray, free: np.ndarray) -> dict:
    """K_min and the default K from network logits over the grid.

    Args:
      logits: (N,) float32 logits of p_free over all grid states.
      free: (N,) bool, the target label (free, with margin in certified mode).

    Returns:
      dict with `logit_k_min` (largest unsafe logit), `k_min` (= sigmoid of it),
      `logit_k` (chosen: + GATE_SLACK_LOGIT), `k`, `p` (GJK-call rate at K) and
      `p_unsafe` (fraction not free).
    """
    logits = np.asarray(logits, np.float64)
    unsafe = ~np.asarray(free)
    logit_k_min = float(logits[unsafe].max()) if unsafe.any() else -np.inf
    logit_k = logit_k_min + GATE_SLACK_LOGIT
    return {
        "logit_k_min": logit_k_min,
        "k_min": float(_sigmoid(logit_k_min)),
        "logit_k": logit_k,
        "k": float(_sigmoid(logit_k)),
        "p": float(np.mean(logits <= logit_k)),
        "p_unsafe": float(np.mean(unsafe)),
    }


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
