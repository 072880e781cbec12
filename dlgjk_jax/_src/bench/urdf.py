"""`dlgjk bench urdf`: `exact_check` on a URDF robot against Pinocchio + coal, on our hulls
and on the URDF's original geometry, verdicts compared."""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

from ..checking import exact, verdicts
from ..robots.types import Robot
from . import conservativeness as cons
from .result import BenchResult
from .timing import VERDICT_TOLERANCE_M, best_of


@dataclasses.dataclass(frozen=True)
class UrdfResult(BenchResult):
    """`bench_urdf`'s figures: `exact_check` states/s against Pinocchio + coal on our hulls and
    on the URDF's original geometry, and the verdicts compared."""

    original_geometry_pairs: int
    original_collisions_states_per_s: float
    over_original_collisions: float
    original_parallel_states_per_s: float
    over_original_parallel: float
    original_false_free: int
    original_checked_states: int
    exact_collides_states_per_s: float
    collides_over_collisions_parallel: float
    collides_over_original_parallel: float
    collides_verdict_differences: int
    """States where `exact_collides` and a converged `exact_check` differ (must be 0)."""
    collides_unconverged_alarms: int
    """States `exact_collides` certifies free where `exact_check`'s distance-mode GJK did
    not converge (rounding made it cycle), so said "collision" by the safety rule: a
    false alarm of `exact_check`, not a difference of the rule."""
    robot: str
    device: str
    n_devices: int
    collider_pairs: int
    states: int
    colliding_fraction: float
    exact_check_states_per_s: float
    exact_check_first_call_s: float
    compute_distances_states_per_s: float
    compute_collisions_states_per_s: float
    collisions_parallel_states_per_s: float
    threads: int
    over_compute_distances: float
    over_compute_collisions: float
    over_collisions_parallel: float
    verdict_mismatches: int
    verdict_differences_near_contact: int
    peer_verdicts_contradicting_its_distance: int
    false_alarms_not_converged: int
    false_free: int
    verdict_tolerance_m: float
    max_distance_error_m: float
    uniform_free_states: int
    false_alarm_fraction: float | None
    """Of the uniform states the original geometry calls free, the share we call colliding."""
    boundary_states: int
    boundary_clearance_p50_m: float | None
    """Median true clearance (original geometry) of states at our contact boundary."""
    boundary_clearance_p90_m: float | None
    boundary_clearance_p99_m: float | None
    boundary_clearance_max_m: float | None
    boundary_false_free: int

    def text(self) -> str:
        return _text(self.to_json())


def bench_urdf(
    robot: Robot, *, states: int = 65_536, boundary: int = 200, threads: int = 2, seed: int = 0,
    package_dirs=None,
) -> UrdfResult:  # fmt: skip
    """`exact_check` on a URDF robot (`robot_from_urdf`, `example_robot`) against
    Pinocchio + coal, same colliders (our hulls), same collider pairs, same random
    states; returns figures. `package_dirs`: as for `robot_from_urdf`, for Pinocchio's
    reading of the original meshes. `boundary`: states bisected to our own contact
    boundary for the conservativeness figures (`bench.conservativeness`).

    Peers (one state per call unless stated, from Python): `computeDistances` (all
    pair distances, like `exact_check`), `computeCollisions` (verdicts, all pairs), and
    `computeCollisionsInParallel` over a GeometryPool of `threads` C++ threads (whole
    batch in one call, stops at a state's first colliding pair); and `computeCollisions`
    on the URDF's original collision geometry (what a user would run without our
    hulls), which also judges our verdicts: no state it calls colliding may be free.
    """
    from ..judges import PinocchioReference

    ref = PinocchioReference(robot)
    # read the original geometry first: a mesh it cannot find fails here, not minutes in
    orig = PinocchioReference(robot, package_dirs, geometry="original")  # what a user runs
    rng = np.random.default_rng(seed)
    q = rng.uniform(*robot.sample_range, (states, robot.n_joints))
    q32 = q.astype(np.float32)
    chunk = exact.DEFAULT_CHUNK
    start = time.perf_counter()
    exact.exact_check(robot, q32[:chunk])  # traces and compiles, or loads from the cache
    first_s = time.perf_counter() - start
    t_ours = best_of(lambda: exact.exact_check(robot, q32), 2)
    ours = exact.exact_check(robot, q32)
    verdicts.exact_collides(robot, q32[:chunk])  # compiles
    t_collides = best_of(lambda: verdicts.exact_collides(robot, q32), 2)
    collides = verdicts.exact_collides(robot, q32)
    configs = ref.configurations(q)
    peer = min(states, 20_000)
    t_dist = best_of(lambda: ref.distance_loop(configs[:, :peer]), 2)
    t_coll = best_of(lambda: ref.collision_loop(configs[:, :peer]), 2)
    t_par = best_of(lambda: ref.collisions_parallel(configs, threads), 2)
    par = ref.collisions_parallel(configs, threads)
    check = min(states, 10_000)
    rate = states / t_ours
    orig_hit = orig.collides_any(q[:check])
    original = _original_figures(orig, q, configs, ours, rate, threads, orig_hit)
    tight = cons.conservativeness(
        robot, orig, q[:check], ours.collision[:check], orig_hit, boundary=boundary
    )
    parallel = (states / t_par, original["original_parallel_states_per_s"])
    return UrdfResult.from_figures(
        {
            **original,
            "robot": robot.name,
            "device": str(jax.devices()[0]),
            "n_devices": jax.device_count(),
            "collider_pairs": robot.n_collider_pairs,
            "states": states,
            "colliding_fraction": float(np.mean(ours.collision)),
            "exact_check_states_per_s": rate,
            "exact_check_first_call_s": first_s,
            "compute_distances_states_per_s": peer / t_dist,
            "compute_collisions_states_per_s": peer / t_coll,
            "collisions_parallel_states_per_s": states / t_par,
            "threads": threads,
            "over_compute_distances": rate / (peer / t_dist),
            "over_compute_collisions": rate / (peer / t_coll),
            "over_collisions_parallel": rate / (states / t_par),
            **_verdict_figures(ref, q, ours, par, check),
            **_collides_figures(states / t_collides, parallel, collides, ours),
            **cons.figures(tight),
        }
    )


def _collides_figures(rate: float, parallel: tuple[float, float], collides, ours) -> dict:
    """`exact_collides` (verdicts only, stopping at a state's first colliding pair, as
    `computeCollisionsInParallel` does): its rate, its ratios to the `parallel` rates
    (on our hulls, on the original geometry) and its verdicts against `exact_check`'s:
    equal wherever `exact_check` converged; where it did not, `exact_collides`, which
    stops once separation is certified, may certify free what `exact_check` refused."""
    differ = np.asarray(collides) != np.asarray(ours.collision)
    alarms = differ & ~np.asarray(collides) & ~np.asarray(ours.converged)
    return {
        "exact_collides_states_per_s": rate,
        "collides_over_collisions_parallel": rate / parallel[0],
        "collides_over_original_parallel": rate / parallel[1],
        "collides_verdict_differences": int(np.sum(differ & ~alarms)),
        "collides_unconverged_alarms": int(np.sum(alarms)),
    }


def _original_figures(orig, q, configs, ours, rate: float, threads: int, orig_hit) -> dict:
    """Pinocchio on the URDF's original geometry: its rates (loop and parallel), our
    ratios to them, and the states `orig_hit` ((check,) bool, its verdicts at the first
    states) calls colliding that we call free."""
    check = len(orig_hit)
    states = len(q)
    orig_configs = configs[:, : min(states, 5_000)]
    t_orig = best_of(lambda: orig.collision_loop(orig_configs), 2)
    all_orig = orig.configurations(q)
    t_orig_par = best_of(lambda: orig.collisions_parallel(all_orig, threads), 2)
    return {
        "original_geometry_pairs": len(orig.pair_owner),
        "original_collisions_states_per_s": orig_configs.shape[1] / t_orig,
        "over_original_collisions": rate / (orig_configs.shape[1] / t_orig),
        "original_parallel_states_per_s": states / t_orig_par,
        "over_original_parallel": rate / (states / t_orig_par),
        "original_false_free": int(np.sum(orig_hit & ~ours.collision[:check])),
        "original_checked_states": check,
    }


def _verdict_figures(ref, q, ours, par, check: int) -> dict:
    """Our verdicts against Pinocchio's on our hulls (`par`, every state): differences
    beyond and within `VERDICT_TOLERANCE_M` of contact, false alarms of non-converged
    GJK, false "free"; the largest distance error on the first `check` free states."""
    differ = np.flatnonzero(ours.collision != par)
    signed = ref.distances(q[differ]).min(1)  # coal's own distance: the judge of the two
    near = np.abs(signed) <= VERDICT_TOLERANCE_M
    alarm = ~ours.converged[differ] & ours.collision[differ]  # float32 GJK gave up: "collision"
    unsafe = differ[~ours.collision[differ]]  # we say free, Pinocchio collides
    peer_wrong = ~near & ((signed < 0) == ours.collision[differ])  # coal's distance sides with us
    dist = ref.distances(q[:check])
    free = ~ours.collision[:check]
    return {
        "verdict_mismatches": int(np.sum(~near & ~alarm & ~peer_wrong)),
        "peer_verdicts_contradicting_its_distance": int(np.sum(peer_wrong)),
        "verdict_differences_near_contact": int(np.sum(near & ~alarm)),
        "false_alarms_not_converged": int(np.sum(alarm)),
        "false_free": int(len(unsafe)),
        "verdict_tolerance_m": VERDICT_TOLERANCE_M,
        "max_distance_error_m": float(np.max(np.abs(ours.distance[:check] - dist.min(1))[free])),
    }


def _text(res: dict) -> str:
    """`bench_urdf`'s figures as a two-column table."""
    rows = _rate_rows(res) + _collides_rows(res) + _verdict_rows(res)
    width = max(len(r[0]) for r in rows)
    head = (
        f"dlgjk bench urdf -- robot {res['robot']}, {res['states']:,} random states, "
        f"{res['device']} x{res['n_devices']}"
    )
    return "\n".join([head] + [f"  {k:<{width}}  {v:>12}" for k, v in rows])


def _rate_rows(res: dict) -> list[tuple[str, str]]:
    """The rates and ratios of `_text`'s table."""
    return [
        (
            f"exact_check states/s (float32, {res['collider_pairs']} pairs)",
            f"{res['exact_check_states_per_s']:,.0f}",
        ),
        (
            "Pinocchio computeDistances states/s (loop)",
            f"{res['compute_distances_states_per_s']:,.0f}",
        ),
        (
            "Pinocchio computeCollisions states/s (loop)",
            f"{res['compute_collisions_states_per_s']:,.0f}",
        ),
        (
            f"Pinocchio computeCollisionsInParallel states/s ({res['threads']} threads)",
            f"{res['collisions_parallel_states_per_s']:,.0f}",
        ),
        ("ratio exact_check / computeDistances", f"{res['over_compute_distances']:.2f}x"),
        ("ratio exact_check / computeCollisions", f"{res['over_compute_collisions']:.2f}x"),
        (
            "ratio exact_check / computeCollisionsInParallel",
            f"{res['over_collisions_parallel']:.2f}x",
        ),
        (
            f"Pinocchio computeCollisions, original geometry "
            f"({res['original_geometry_pairs']} pairs), states/s",
            f"{res['original_collisions_states_per_s']:,.0f}",
        ),
        ("ratio exact_check / original-geometry loop", f"{res['over_original_collisions']:.2f}x"),
        (
            f"Pinocchio computeCollisionsInParallel, original geometry ({res['threads']} "
            "threads), states/s",
            f"{res['original_parallel_states_per_s']:,.0f}",
        ),
        (
            "ratio exact_check / original-geometry parallel",
            f"{res['over_original_parallel']:.2f}x",
        ),
        (
            f"original geometry colliding, ours free ({res['original_checked_states']:,} "
            f"states; must be 0)",
            f"{res['original_false_free']}",
        ),
    ]


def _collides_rows(res: dict) -> list[tuple[str, str]]:
    """The `exact_collides` rows of `_text`'s table."""
    return [
        ("exact_collides states/s (verdicts only)", f"{res['exact_collides_states_per_s']:,.0f}"),
        (
            "ratio exact_collides / computeCollisionsInParallel",
            f"{res['collides_over_collisions_parallel']:.2f}x",
        ),
        (
            "ratio exact_collides / original-geometry parallel",
            f"{res['collides_over_original_parallel']:.2f}x",
        ),
        (
            "exact_collides verdicts differing from exact_check (must be 0)",
            f"{res['collides_verdict_differences']}",
        ),
        (
            "exact_collides free, exact_check not converged so 'collision'",
            f"{res['collides_unconverged_alarms']}",
        ),
    ]


def _verdict_rows(res: dict) -> list[tuple[str, str]]:
    """The first call, colliding share and verdict rows of `_text`'s table."""
    return [
        (
            f"exact_check first call, {exact.DEFAULT_CHUNK:,} states (s)",
            f"{res['exact_check_first_call_s']:.1f}",
        ),
        ("colliding states", f"{res['colliding_fraction']:.1%}"),
        (
            f"verdicts differing, |d| > {res['verdict_tolerance_m']:g} m (must be 0)",
            f"{res['verdict_mismatches']}",
        ),
        (
            f"verdicts differing, |d| <= {res['verdict_tolerance_m']:g} m",
            f"{res['verdict_differences_near_contact']}",
        ),
        (
            "verdicts differing: computeCollisions missed an overlap coal measures",
            f"{res['peer_verdicts_contradicting_its_distance']}",
        ),
        (
            "verdicts differing: float32 GJK not converged, so 'collision'",
            f"{res['false_alarms_not_converged']}",
        ),
        ("of all differing: ours free, Pinocchio colliding", f"{res['false_free']}"),
        ("max |distance - coal| on free states (m)", f"{res['max_distance_error_m']:.1e}"),
        *cons.rows(res),
    ]
