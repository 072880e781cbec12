"""Benchmarks that print their figures (`dlgjk bench ...`); never timed tests.

`bench_gjk` measures, in one run on one machine:
  (a) this GJK's pair queries per second, batched (`vmap(gjk)` and the compacted
      `gjk_batch`), on the robot's own collider pairs posed at random
      configurations (float32);
  (b) `coal.distance` on the same pairs, called from Python with hulls built once
      and per-query transforms (coal's usual use), and the ratio a / b;
  (c) `exact_check` states per second for one arm pair (steady state);
  (d) the JIT compile time of `exact_check`'s chunk kernel.
"""

from __future__ import annotations

import os
import pathlib
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..checking import colliders, exact
from ..geometry.gjk_distance import DEFAULT_ITERATIONS, RELATIVE_GAP_EPS, gjk, gjk_batch
from ..robots.kinematics import forward_kinematics
from ..robots.types import Robot

VERDICT_TOLERANCE_M = 1e-4
"""`bench urdf` and the Pinocchio tests: verdicts may differ only where the reference
distance is within this of zero (float32 poses and GJK tolerance; checking/motions.py's
DISTANCE_ABSOLUTE_ERROR)."""


def _best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return min(times)


def _posed_pairs(robot: Robot, q: np.ndarray, pair):
    """World-frame vertex arrays of every collider pair of `pair` at each state."""
    frames = np.asarray(forward_kinematics(robot, q.astype(np.float64)))
    tables = colliders.collider_tables(robot)
    arm_a, arm_b = pair
    checked = robot.collider_pairs(arm_a, arm_b)
    pa, pb, poses = [], [], []
    for s in range(len(q)):
        for i, j in checked:
            ti = frames[s, tables["link"][i]]
            tj = frames[s, tables["link"][j]]
            pa.append(tables["points"][i] @ ti[:3, :3].T + ti[:3, 3])
            pb.append(tables["points"][j] @ tj[:3, :3].T + tj[:3, 3])
            poses.append((i, ti, j, tj))
    return np.array(pa), np.array(pb), poses


def _gjk_tolerance(distance) -> np.ndarray:
    """Distance error GJK's float32 stopping rule allows (m): its relative gap
    criterion times the distance, plus float32 rounding of metre-scale supports."""
    rel = RELATIVE_GAP_EPS * float(np.finfo(np.float32).eps)
    return rel * np.abs(np.asarray(distance, np.float64)) + exact.free_tolerance(np.float32)


def bench_gjk(
    robot: Robot,
    *,
    pair=("LF", "RF"),
    queries: int = 200_000,
    coal_queries: int = 20_000,
    states: int = 131_072,
    seed: int = 0,
) -> dict:
    """Run the GJK and exact-check benchmark; returns a dict of figures."""
    rng = np.random.default_rng(seed)
    n_pairs = len(robot.collider_pairs(*pair))
    q = rng.uniform(*robot.sample_range, (-(-queries // n_pairs), robot.n_joints))
    pa, pb, poses = _posed_pairs(robot, q, pair)
    pa, pb, poses = pa[:queries], pb[:queries], poses[:queries]
    a32, b32 = jnp.asarray(pa, jnp.float32), jnp.asarray(pb, jnp.float32)
    kernel = jax.jit(jax.vmap(lambda x, y: gjk(x, y, iterations=DEFAULT_ITERATIONS)))
    out = kernel(a32, b32)
    jax.block_until_ready(out)
    t_vmap = _best_of(lambda: kernel(a32, b32), 3)
    staged = jax.jit(lambda x, y: gjk_batch(x, y, iterations=DEFAULT_ITERATIONS))
    jax.block_until_ready(staged(a32, b32))
    t_gjk = _best_of(lambda: staged(a32, b32), 3)
    gjk_rate = len(pa) / t_gjk

    native = _native_rates(robot, poses, out)
    result = {
        "robot": robot.name,
        "pair": "-".join(pair),
        "kernel": exact.backend_info()["kernel"],
        "device": str(jax.devices()[0]),
        "n_devices": jax.device_count(),
        "gjk_queries": len(pa),
        "gjk_queries_per_s": gjk_rate,
        "gjk_vmap_queries_per_s": len(pa) / t_vmap,
        "gjk_converged_fraction": float(np.mean(np.asarray(out.converged))),
        "gjk_mean_iterations": float(np.mean(np.asarray(out.iterations))),
    }
    # the profile's unit: one GJK iteration of one query (support points, sub-algorithm)
    result["gjk_ns_per_query_iteration"] = 1e9 / (gjk_rate * result["gjk_mean_iterations"])
    result.update(native)
    shapes = _coal_shapes(robot)
    model_rate = _coal_model_rate(robot, poses[:coal_queries], len(robot.collider_pairs(*pair)))
    if model_rate is not None:
        result["coal_model_queries_per_s"] = model_rate
        for key in ("native", "native_check"):
            if f"{key}_queries_per_s" in result:
                result[f"{key}_over_coal_model"] = result[f"{key}_queries_per_s"] / model_rate
    if shapes is not None:
        coal = shapes[0]
        req = coal.DistanceRequest()
        calls = _coal_calls(shapes, poses[:coal_queries])
        start = time.perf_counter()
        coal_d = []
        for ha, ta, hb, tb in calls:  # a DistanceResult keeps its minimum: one per query
            coal_d.append(coal.distance(ha, ta, hb, tb, req, coal.DistanceResult()))
        t_coal = time.perf_counter() - start
        coal_rate = len(calls) / t_coal
        ours = np.asarray(out.distance)[: len(calls)]
        result.update(
            {
                "coal_queries": len(calls),
                "coal_queries_per_s": coal_rate,
                "gjk_over_coal": gjk_rate / coal_rate,
                # coal answers one arm pair by querying all its collider pairs:
                "coal_pair_states_per_s": coal_rate / n_pairs,
                "max_abs_diff_vs_coal_m": float(np.max(np.abs(ours - np.maximum(coal_d, 0)))),
                # <= 1: within GJK's stopping rule, RELATIVE_GAP_EPS * eps * d + 10 um
                "max_diff_over_gjk_tolerance": float(
                    np.max(np.abs(ours - np.maximum(coal_d, 0)) / _gjk_tolerance(coal_d))
                ),
            }
        )

    qs = rng.uniform(*robot.sample_range, (states, robot.n_joints)).astype(np.float32)
    chunk = exact.DEFAULT_CHUNK
    pairs = (tuple(pair),)
    compile_s = _cold_compile_seconds(robot, pairs, chunk)
    exact.exact_check(robot, qs[:chunk], pairs=pairs)  # warm the cache
    t_check = _best_of(lambda: exact.exact_check(robot, qs, pairs=pairs), 2)
    result.update(
        {
            "exact_check_states": states,
            "exact_check_states_per_s": states / t_check,
            "exact_check_compile_s": compile_s,
        }
    )
    if "coal_pair_states_per_s" in result:
        result["exact_check_over_coal"] = (
            result["exact_check_states_per_s"] / result["coal_pair_states_per_s"]
        )
    return result


def _native_rates(robot: Robot, poses, reference) -> dict:
    """Queries/s of the native kernel (`posed_gjk`, distance and check mode) on the
    `_posed_pairs` queries, with their verdict differences from `reference` (the
    pure-JAX `gjk` on the same queries); {} where the native kernel is not built."""
    from ..geometry.native_library import native_available
    from ..geometry.posed import posed_gjk

    if not native_available():
        return {}
    table = jnp.asarray(colliders.collider_tables(robot)["points"], jnp.float32)
    ends = []
    for side in ((0, 1), (2, 3)):
        col = np.array([p[side[0]] for p in poses], np.int32)
        frame = np.array([p[side[1]] for p in poses])
        ends += [col, frame[:, :3, :3].astype(np.float32), frame[:, :3, 3].astype(np.float32)]
    operands = [jnp.asarray(x) for x in ends]
    tol = exact.free_tolerance(jnp.float32)
    out = {}
    for key, options in (("native", {}), ("native_check", {"free_tolerance": tol})):
        kernel = jax.jit(lambda *a, o=options: posed_gjk(table, *a, backend="native", **o))
        res = kernel(*operands)
        jax.block_until_ready(res)
        out[f"{key}_queries_per_s"] = len(poses) / _best_of(lambda k=kernel: k(*operands), 3)
        free = np.asarray(exact.certified_free(res.converged, res.lower_bound, jnp.float32))
        want = np.asarray(
            exact.certified_free(reference.converged, reference.distance_lower_bound, jnp.float32)
        )
        out[f"{key}_verdict_differences"] = int(np.sum(free != want))
    return out


def _coal_model_rate(robot: Robot, poses, per_state: int) -> float | None:
    """coal queries/s as Pinocchio users run them: the collider hulls in one
    `GeometryModel` with every collider pair of the benchmarked arm pair, placed at
    each state (`oMg`) and measured by one `computeDistances` (coal's C++ loop over
    the pairs) per state; None without Pinocchio."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    shapes = _coal_shapes(robot)
    geometry = pin.GeometryModel()
    for k, hull in enumerate(shapes[1]):
        geometry.addGeometryObject(pin.GeometryObject(f"c{k}", 0, 0, pin.SE3.Identity(), hull))
    for i, j in {(i, j) for i, _, j, _ in poses}:
        geometry.addCollisionPair(pin.CollisionPair(int(i), int(j)))
    data = pin.GeometryData(geometry)
    states = [poses[s : s + per_state] for s in range(0, len(poses), per_state)]
    placements = [  # per state: the pose of every collider it holds
        [(int(i), pin.SE3(ti[:3, :3], ti[:3, 3])) for i, ti, _, _ in chunk]
        + [(int(j), pin.SE3(tj[:3, :3], tj[:3, 3])) for _, _, j, tj in chunk]
        for chunk in states
    ]
    start = time.perf_counter()
    for placed in placements:
        for k, placement in placed:
            data.oMg[k] = placement
        pin.computeDistances(geometry, data)
    return len(poses) / (time.perf_counter() - start)


def _cold_compile_seconds(robot: Robot, pairs, chunk: int) -> float:
    """Seconds to compile `exact_check`'s chunk program for `pairs` with the persistent
    compilation cache bypassed (a cold compile, whatever the cache holds): a child
    process, with JAX's cache off (`JAX_ENABLE_COMPILATION_CACHE=false`), lowers the
    program and times its compile alone."""
    import pickle
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        spec = pathlib.Path(folder) / "robot.pickle"
        spec.write_bytes(pickle.dumps((robot, pairs, chunk)))
        env = dict(os.environ, JAX_ENABLE_COMPILATION_CACHE="false")
        out = subprocess.run(
            [sys.executable, "-c", _COLD_COMPILE, str(spec)],
            capture_output=True, text=True, check=True, env=env,
        )  # fmt: skip
    return float(out.stdout.strip().splitlines()[-1])


_COLD_COMPILE = """
import pickle, sys, time
import jax.numpy as jnp
from dlgjk_jax.checking import exact
from dlgjk_jax.geometry.gjk_distance import DEFAULT_ITERATIONS
robot, pairs, chunk = pickle.load(open(sys.argv[1], "rb"))
lowered = exact._check_chunk.lower(
    jnp.zeros((chunk, robot.n_joints), jnp.float32), *exact._chunk_tables(robot, pairs),
    robot=robot, iterations=DEFAULT_ITERATIONS, block=chunk // 8,
    backend=exact.kernel_backend(),
)
start = time.perf_counter()
lowered.compile()
print(time.perf_counter() - start)
"""


def format_gjk(res: dict) -> str:
    rows = [
        ("GJK queries/s, vmap(gjk) (float32)", f"{res['gjk_vmap_queries_per_s']:,.0f}"),
        ("GJK queries/s, gjk_batch (compacted)", f"{res['gjk_queries_per_s']:,.0f}"),
        ("GJK iterations per query, mean", f"{res['gjk_mean_iterations']:.2f}"),
        ("gjk_batch ns per query-iteration", f"{res['gjk_ns_per_query_iteration']:,.0f}"),
    ]
    if "native_queries_per_s" in res:
        rows += [
            ("GJK queries/s, native kernel", f"{res['native_queries_per_s']:,.0f}"),
            (
                "GJK queries/s, native kernel, check mode",
                f"{res['native_check_queries_per_s']:,.0f}",
            ),
            (
                "native verdicts differing from gjk (distance, check)",
                f"{res['native_verdict_differences']}, {res['native_check_verdict_differences']}",
            ),
        ]
    if "coal_model_queries_per_s" in res:
        rows += [
            (
                "coal queries/s, Pinocchio computeDistances",
                f"{res['coal_model_queries_per_s']:,.0f}",
            ),
        ]
        if "native_over_coal_model" in res:
            rows += [
                ("ratio native / coal (computeDistances)", f"{res['native_over_coal_model']:.2f}x"),
                (
                    "ratio native check / coal (computeDistances)",
                    f"{res['native_check_over_coal_model']:.2f}x",
                ),
            ]
    if "coal_queries_per_s" in res:
        rows += [
            ("coal.distance queries/s (Python loop)", f"{res['coal_queries_per_s']:,.0f}"),
            ("ratio gjk_batch / coal", f"{res['gjk_over_coal']:.2f}x"),
            ("max |distance - coal| (m)", f"{res['max_abs_diff_vs_coal_m']:.2e}"),
        ]
    rows += [
        (f"exact_check states/s ({res['pair']})", f"{res['exact_check_states_per_s']:,.0f}"),
        ("exact_check compile time, cold (s)", f"{res['exact_check_compile_s']:.1f}"),
    ]
    if "exact_check_over_coal" in res:
        rows += [
            (
                f"coal, all {res['pair']} collider pairs, states/s",
                f"{res['coal_pair_states_per_s']:,.0f}",
            ),
            ("ratio exact_check / coal (whole arm pair)", f"{res['exact_check_over_coal']:.2f}x"),
        ]
    width = max(len(r[0]) for r in rows)
    head = (
        f"dlgjk bench gjk -- robot {res['robot']}, {res['device']} x{res['n_devices']}, "
        f"exact_check kernel: {res['kernel']}"
    )
    return "\n".join([head] + [f"  {k:<{width}}  {v:>12}" for k, v in rows])


def bench_guard(robot: Robot, *, commands: int = 2000, seed: int = 0) -> dict:
    """Latency of `Guard.allow` for single commands (the paper's 50 Hz mode), after
    warm-up, on uniformly random commands and on commands near contact (grid states
    of each pair moved off the grid), side by side with a single-state `exact_check`."""
    from ..learning.grids import dl_train_grid
    from ..learning.guard import Guard

    rng = np.random.default_rng(seed)
    guard = Guard.pretrained(robot)
    uniform = rng.uniform(robot.lower, robot.upper, (commands, robot.n_joints))
    near = []
    for pair in robot.pairs:
        grid = dl_train_grid(robot, pair)
        q = grid.configurations(robot, rng.integers(0, grid.size, commands // 3), np.float64)
        near.append(
            np.clip(q + rng.uniform(-0.5, 0.5, q.shape) * robot.step, robot.lower, robot.upper)
        )
    sets = {
        "uniform": uniform.astype(np.float32),
        "near_contact": np.concatenate(near).astype(np.float32),
    }
    for q in sets.values():  # warm-up: compile every pair's exact kernel path
        for x in q[:50]:
            guard.allow(x)
    out = {"robot": robot.name, "commands": commands, "exact_step": guard.exact_step}
    for name, q in sets.items():
        lat, allowed = [], 0
        for x in q:
            start = time.perf_counter()
            allowed += guard.allow(x)
            lat.append(time.perf_counter() - start)
        lat = np.array(lat) * 1e6
        out[name] = {
            "p50_us": float(np.percentile(lat, 50)),
            "p99_us": float(np.percentile(lat, 99)),
            "max_us": float(lat.max()),
            "allowed_fraction": allowed / len(q),
        }
    exact.exact_check(robot, sets["uniform"][:1])
    lat = []
    for x in sets["uniform"][:500]:
        start = time.perf_counter()
        exact.exact_check(robot, x[None])
        lat.append(time.perf_counter() - start)
    lat = np.array(lat) * 1e6
    out["exact_check_single"] = {
        "p50_us": float(np.percentile(lat, 50)),
        "p99_us": float(np.percentile(lat, 99)),
    }
    return out


def format_guard(res: dict) -> str:
    lines = [
        f"dlgjk bench guard -- robot {res['robot']}, latency of one command after warm-up, "
        f"exact step: {res['exact_step']}"
    ]
    lines.append(
        f"  {'commands':<34} {'p50 (us)':>9} {'p99 (us)':>9} {'max (us)':>9} {'allowed':>8}"
    )
    for name in ("uniform", "near_contact"):
        r = res[name]
        lines.append(
            f"  Guard.allow, {name:<21} {r['p50_us']:>9.0f} {r['p99_us']:>9.0f} "
            f"{r['max_us']:>9.0f} {r['allowed_fraction']:>8.1%}"
        )
    r = res["exact_check_single"]
    lines.append(
        f"  {'exact_check, one state (uniform)':<34} {r['p50_us']:>9.0f} {r['p99_us']:>9.0f}"
    )
    lines.append(
        "  (bound: p99 < 200 us back to back, < 400 us paced at 50 Hz with --soak; the "
        "50 Hz control period is 20 ms)"
    )
    return "\n".join(lines)


INPUT_CHUNK = 1 << 20
"""Grid states whose DLNet inputs `_grid_inference` builds at a time."""


def _grid_inputs(model, grid) -> np.ndarray:
    """(grid.size, 3) float32 DLNet inputs (snapped, normalised) of a pair's grid."""
    from ..learning.model_file import snap_to_grid

    x = np.empty((grid.size, 3), np.float32)
    for start in range(0, grid.size, INPUT_CHUNK):  # small temporaries (fast to allocate)
        flat = np.arange(start, min(start + INPUT_CHUNK, grid.size))
        x[flat] = model.normaliser(snap_to_grid(model, grid.reduced(flat)))
    return x


def _grid_inference(model, x: np.ndarray, backend: str | None = None) -> tuple[float, np.ndarray]:
    """(best of 2 seconds, (N,) logits) of DLNet over the inputs x, batched with the
    `backend` kernel ("native", "jax", or None: the native one where built), after a
    warm-up call."""
    from ..learning.dlnet import evaluate

    out = []

    def run():
        out.clear()  # the previous logits freed first: the same memory as a fresh run
        out.append(evaluate(model.params, x, model.hidden, backend=backend))
        return out[0]

    evaluate(model.params, x[: 1 << 20], model.hidden, backend=backend)  # compile
    return _best_of(run, 2), np.asarray(out[0])  # the logits of the last timed run


def bench_dlnet(robot: Robot) -> dict:
    """Inference time of each shipped DLNet over its pair's whole DL-Train grid
    (13.2 million states for `four_arm`), batched on the CPU, after a warm-up call,
    with the kernel in use (`seconds`, the native one where built) and the pure-JAX
    one (`seconds_jax`) side by side; the inputs (grid coordinates, snapped and
    normalised) are built before timing. P, the GJK-call rate at the model's K, is
    recomputed from the first kernel's logits (`p`) beside the figure the model file
    holds (`p_model_file`); `max_logit_difference` is the largest difference between
    the two kernels' logits, and `rounding_slack` the proven bound K covers."""
    from ..geometry.native_library import native_available
    from ..learning.grids import dl_train_grid
    from ..learning.model_file import load_model, model_path

    backend = "native" if native_available() else "jax"
    out: dict[str, Any] = {"robot": robot.name, "device": str(jax.devices()[0])}
    out["backend"], out["pairs"] = backend, {}
    for pair in robot.pairs:
        model = load_model(model_path(robot, pair), robot, pair)
        grid = dl_train_grid(robot, pair)
        x = _grid_inputs(model, grid)
        seconds, logits = _grid_inference(model, x, backend)
        seconds_jax, logits_jax = _grid_inference(model, x, "jax")
        del x
        out["pairs"]["-".join(pair)] = {
            "states": grid.size,
            "seconds": seconds,
            "seconds_jax": seconds_jax,
            "speedup": seconds_jax / seconds,
            "max_logit_difference": float(np.abs(logits - logits_jax).max()),
            "rounding_slack": model.metadata["threshold"]["rounding_slack"],
            "us_per_state": seconds / grid.size * 1e6,
            "k_min": model.metadata["threshold"]["k_min"],
            "p": float(np.mean(logits <= model.logit_k)),  # recomputed over the grid
            "p_model_file": model.metadata["threshold"]["p"],
            "p_unsafe": model.metadata["threshold"]["p_unsafe"],
            "margin_m": model.metadata["margin_m"],
            "training_s": model.metadata["training"]["seconds"],
        }
    return out


def format_dlnet(res: dict) -> str:
    lines = [
        f"dlgjk bench dlnet -- robot {res['robot']}, {res['device']}; shipped models, "
        f"inference over the whole DL-Train grid, {res['backend']} kernel and pure JAX",
        f"  {'pair':<6} {'states':>11} {'inference':>10} {'per state':>10} {'pure JAX':>9} "
        f"{'K_min':>9} {'P':>7} {'P_unsafe':>8} {'margin':>8} {'training':>9}",
    ]
    for pair, r in res["pairs"].items():
        lines.append(
            f"  {pair:<6} {r['states']:>11,} {r['seconds']:>8.2f} s "
            f"{r['us_per_state'] * 1000:>7.1f} ns {r['seconds_jax']:>7.2f} s "
            f"{r['k_min']:>9.6f} {r['p']:>7.2%} {r['p_unsafe']:>8.2%} "
            f"{r['margin_m'] * 1000:>5.2f} mm {r['training_s'] / 60:>6.1f} min"
        )
    for pair, r in res["pairs"].items():
        lines.append(
            f"  {pair}: kernels differ by at most {r['max_logit_difference']:.1e} in logit; "
            f"K sits {r['rounding_slack']:.3f} above K_min, the proven bound for any order"
        )
    lines.append("  (bound: whole grid < 0.5 s)")
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# `dlgjk bench paper`: the paper's Tables 3-8 and Fig. 18, with baselines
# ---------------------------------------------------------------------------


def _coal_shapes(robot: Robot):
    """coal convex hulls of the robot's colliders (built once), or None without coal."""
    try:
        import coal
    except ImportError:
        return None
    hulls = []
    for c in robot.colliders:
        v = coal.StdVec_Vec3s()
        for p in c.points:
            v.append(p)
        hulls.append(coal.Convex.convexHull(v, False, ""))
    return coal, hulls


def _coal_calls(shapes, poses) -> list:
    """coal.distance arguments (hull, transform, hull, transform) for `_posed_pairs` poses."""
    coal, hulls = shapes
    return [
        (
            hulls[i],
            coal.Transform3s(ti[:3, :3].copy(), ti[:3, 3].copy()),
            hulls[j],
            coal.Transform3s(tj[:3, :3].copy(), tj[:3, 3].copy()),
        )
        for i, ti, j, tj in poses
    ]


def _coal_seconds_per_state(robot: Robot, pair, q: np.ndarray, shapes) -> float:
    """Seconds per state of coal.distance on every collider pair of `pair` (Python loop,
    hulls built once, transforms prepared outside the timer)."""
    coal = shapes[0]
    calls = _coal_calls(shapes, _posed_pairs(robot, q, pair)[2])
    req = coal.DistanceRequest()
    start = time.perf_counter()
    for ha, ta, hb, tb in calls:
        coal.distance(ha, ta, hb, tb, req, coal.DistanceResult())
    return (time.perf_counter() - start) / len(q)


def _latency_us(fn, qs) -> float:
    """Median latency (us) of `fn(q)` over single states `qs`, after two warm-up calls."""
    for x in qs[:2]:
        jax.block_until_ready(fn(x))
    lat = []
    for x in qs:
        start = time.perf_counter()
        jax.block_until_ready(fn(x))
        lat.append(time.perf_counter() - start)
    return float(np.median(lat) * 1e6)


def bench_urdf(
    robot: Robot, *, states: int = 65_536, threads: int = 2, seed: int = 0, package_dirs=None
):
    """`exact_check` on a URDF robot (`robot_from_urdf`, `example_robot`) against
    Pinocchio + coal, same colliders (our hulls), same collider pairs, same random
    states; returns figures. `package_dirs`: as for `robot_from_urdf`, for Pinocchio's
    reading of the original meshes.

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
    t_ours = _best_of(lambda: exact.exact_check(robot, q32), 2)
    ours = exact.exact_check(robot, q32)
    configs = ref.configurations(q)
    peer = min(states, 20_000)
    t_dist = _best_of(lambda: ref.distance_loop(configs[:, :peer]), 2)
    t_coll = _best_of(lambda: ref.collision_loop(configs[:, :peer]), 2)
    t_par = _best_of(lambda: ref.collisions_parallel(configs, threads), 2)
    par = ref.collisions_parallel(configs, threads)
    check = min(states, 10_000)
    dist = ref.distances(q[:check])
    differ = np.flatnonzero(ours.collision != par)
    near = np.abs(ref.distances(q[differ]).min(1)) <= VERDICT_TOLERANCE_M
    alarm = ~ours.converged[differ] & ours.collision[differ]  # float32 GJK gave up: "collision"
    unsafe = differ[~ours.collision[differ]]  # we say free, Pinocchio collides
    n_pairs = sum(len(robot.collider_pairs(*p)) for p in robot.pairs)
    rate = states / t_ours
    orig_configs = configs[:, : min(states, 5_000)]
    t_orig = _best_of(lambda: orig.collision_loop(orig_configs), 2)
    all_orig = orig.configurations(q)
    t_orig_par = _best_of(lambda: orig.collisions_parallel(all_orig, threads), 2)
    orig_hit = orig.collisions(q[:check]).any(1)
    return {
        "original_geometry_pairs": len(orig.pair_owner),
        "original_collisions_states_per_s": orig_configs.shape[1] / t_orig,
        "over_original_collisions": rate / (orig_configs.shape[1] / t_orig),
        "original_parallel_states_per_s": states / t_orig_par,
        "over_original_parallel": rate / (states / t_orig_par),
        "original_false_free": int(np.sum(orig_hit & ~ours.collision[:check])),
        "original_checked_states": check,
        "robot": robot.name,
        "device": str(jax.devices()[0]),
        "n_devices": jax.device_count(),
        "collider_pairs": n_pairs,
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
        "verdict_mismatches": int(np.sum(~near & ~alarm)),
        "verdict_differences_near_contact": int(np.sum(near & ~alarm)),
        "false_alarms_not_converged": int(np.sum(alarm)),
        "false_free": int(len(unsafe)),
        "verdict_tolerance_m": VERDICT_TOLERANCE_M,
        "max_distance_error_m": float(
            np.max(np.abs(ours.distance[:check] - dist.min(1))[~ours.collision[:check]])
        ),
    }


def format_urdf(res: dict) -> str:
    rows = [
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
            "verdicts differing: float32 GJK not converged, so 'collision'",
            f"{res['false_alarms_not_converged']}",
        ),
        ("of all differing: ours free, Pinocchio colliding", f"{res['false_free']}"),
        ("max |distance - coal| on free states (m)", f"{res['max_distance_error_m']:.1e}"),
    ]
    width = max(len(r[0]) for r in rows)
    head = (
        f"dlgjk bench urdf -- robot {res['robot']}, {res['states']:,} random states, "
        f"{res['device']} x{res['n_devices']}"
    )
    return "\n".join([head] + [f"  {k:<{width}}  {v:>12}" for k, v in rows])
