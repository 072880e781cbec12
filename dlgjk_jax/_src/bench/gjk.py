"""`dlgjk bench gjk`: GJK pair queries and `exact_check` states per second, against coal.

`bench_gjk` measures, in one run on one machine:
  (a) this GJK's pair queries per second, batched (`vmap(gjk)` and the compacted
      `gjk_batch`), on the robot's own collider pairs posed at random
      configurations (float32);
  (b) `coal.distance` on the same pairs, called from Python with hulls built once
      and per-query transforms (coal's usual use), and the ratio a / b;
  (c) `exact_check` states per second for one arm pair (steady state);
  (d) the JIT compile time of `exact_check`'s chunk kernel."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..checking import backend, colliders, exact
from ..geometry.gjk_distance import DEFAULT_ITERATIONS, gjk, gjk_batch
from ..geometry.native_library import native_available
from ..geometry.posed import posed_gjk
from ..robots.types import Robot
from .coal_peer import coal_calls, coal_model_rate, coal_shapes
from .result import BenchResult
from .timing import best_of, gjk_tolerance, posed_pairs


@dataclasses.dataclass(frozen=True)
class GjkResult(BenchResult):
    """`bench_gjk`'s figures: GJK pair queries/s (pure JAX, native distance and check mode),
    coal's on the same queries, `exact_check` states/s; the native and coal figures are None
    where that kernel or coal is missing."""

    robot: str
    pair: str
    kernel: str
    device: str
    n_devices: int
    gjk_queries: int
    gjk_queries_per_s: float
    gjk_vmap_queries_per_s: float
    gjk_converged_fraction: float
    gjk_mean_iterations: float
    gjk_ns_per_query_iteration: float
    exact_check_states: int
    exact_check_states_per_s: float
    exact_check_compile_s: float
    native_queries_per_s: float | None = None
    native_verdict_differences: int | None = None
    native_check_queries_per_s: float | None = None
    native_check_verdict_differences: int | None = None
    coal_model_queries_per_s: float | None = None
    native_over_coal_model: float | None = None
    native_check_over_coal_model: float | None = None
    coal_queries: int | None = None
    coal_queries_per_s: float | None = None
    gjk_over_coal: float | None = None
    coal_pair_states_per_s: float | None = None
    max_abs_diff_vs_coal_m: float | None = None
    max_diff_over_gjk_tolerance: float | None = None
    exact_check_over_coal: float | None = None

    def text(self) -> str:
        return _text(self.to_json())


def bench_gjk(
    robot: Robot,
    *,
    pair=("LF", "RF"),
    queries: int = 200_000,
    coal_queries: int = 20_000,
    states: int = 131_072,
    seed: int = 0,
) -> GjkResult:
    """Run the GJK and exact-check benchmark on `queries` collider-pair queries of one
    arm pair and `states` uniform states; returns its `GjkResult`."""
    rng = np.random.default_rng(seed)
    n_pairs = len(robot.collider_pairs(*pair))
    q = rng.uniform(*robot.sample_range, (-(-queries // n_pairs), robot.n_joints))
    pa, pb, poses = posed_pairs(robot, q, pair)
    pa, pb, poses = pa[:queries], pb[:queries], poses[:queries]
    a32, b32 = jnp.asarray(pa, jnp.float32), jnp.asarray(pb, jnp.float32)
    kernel = jax.jit(jax.vmap(lambda x, y: gjk(x, y, iterations=DEFAULT_ITERATIONS)))
    out = kernel(a32, b32)
    jax.block_until_ready(out)
    t_vmap = best_of(lambda: kernel(a32, b32), 3)
    staged = jax.jit(lambda x, y: gjk_batch(x, y, iterations=DEFAULT_ITERATIONS))
    jax.block_until_ready(staged(a32, b32))
    t_gjk = best_of(lambda: staged(a32, b32), 3)
    gjk_rate = len(pa) / t_gjk

    native = _native_rates(robot, poses, out)
    result = {
        "robot": robot.name,
        "pair": "-".join(pair),
        "kernel": backend.backend_info()["kernel"],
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
    result.update(_coal_figures(robot, pair, poses[:coal_queries], out, result))
    result.update(_exact_check_figures(robot, pair, rng, states, result))
    return GjkResult.from_figures(result)


def _coal_figures(robot: Robot, pair, poses, out, ours_rates: dict) -> dict:
    """coal on the same queries `poses`: through a `GeometryModel` (`computeDistances`)
    and per query (`coal.distance`), the ratios to our rates in `ours_rates`, and the
    distance differences from our `out` (the pure-JAX `gjk` results); {} without coal."""
    n_pairs = len(robot.collider_pairs(*pair))
    result = {}
    model_rate = coal_model_rate(robot, poses, n_pairs)
    if model_rate is not None:
        result["coal_model_queries_per_s"] = model_rate
        for key in ("native", "native_check"):
            if f"{key}_queries_per_s" in ours_rates:
                result[f"{key}_over_coal_model"] = ours_rates[f"{key}_queries_per_s"] / model_rate
    shapes = coal_shapes(robot)
    if shapes is None:
        return result
    coal = shapes[0]
    req = coal.DistanceRequest()
    calls = coal_calls(shapes, poses)
    start = time.perf_counter()
    coal_d = []
    for ha, ta, hb, tb in calls:  # a DistanceResult keeps its minimum: one per query
        coal_d.append(coal.distance(ha, ta, hb, tb, req, coal.DistanceResult()))
    coal_rate = len(calls) / (time.perf_counter() - start)
    ours = np.asarray(out.distance)[: len(calls)]
    diff = np.abs(ours - np.maximum(coal_d, 0))
    result.update(
        {
            "coal_queries": len(calls),
            "coal_queries_per_s": coal_rate,
            "gjk_over_coal": ours_rates["gjk_queries_per_s"] / coal_rate,
            # coal answers one arm pair by querying all its collider pairs:
            "coal_pair_states_per_s": coal_rate / n_pairs,
            "max_abs_diff_vs_coal_m": float(np.max(diff)),
            # <= 1: within GJK's stopping rule, RELATIVE_GAP_EPS * eps * d + 10 um
            "max_diff_over_gjk_tolerance": float(np.max(diff / gjk_tolerance(coal_d))),
        }
    )
    return result


def _exact_check_figures(robot: Robot, pair, rng, states: int, rates: dict) -> dict:
    """`exact_check` states/s on `states` uniform states of one arm pair (steady state),
    its cold compile time, and the ratio to coal's pair states/s in `rates`."""
    qs = rng.uniform(*robot.sample_range, (states, robot.n_joints)).astype(np.float32)
    chunk = exact.DEFAULT_CHUNK
    pairs = (tuple(pair),)
    compile_s = _cold_compile_seconds(robot, pairs, chunk)
    exact.exact_check(robot, qs[:chunk], pairs=pairs)  # warm the cache
    t_check = best_of(lambda: exact.exact_check(robot, qs, pairs=pairs), 2)
    result = {
        "exact_check_states": states,
        "exact_check_states_per_s": states / t_check,
        "exact_check_compile_s": compile_s,
    }
    if "coal_pair_states_per_s" in rates:
        result["exact_check_over_coal"] = states / t_check / rates["coal_pair_states_per_s"]
    return result


def _native_rates(robot: Robot, poses, reference) -> dict:
    """Queries/s of the native kernel (`posed_gjk`, distance and check mode) on the
    `posed_pairs` queries, with their verdict differences from `reference` (the
    pure-JAX `gjk` on the same queries); {} where the native kernel is not built."""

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
        out[f"{key}_queries_per_s"] = len(poses) / best_of(lambda k=kernel: k(*operands), 3)
        free = np.asarray(exact.certified_free(res.converged, res.lower_bound, jnp.float32))
        want = np.asarray(
            exact.certified_free(reference.converged, reference.distance_lower_bound, jnp.float32)
        )
        out[f"{key}_verdict_differences"] = int(np.sum(free != want))
    return out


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
from dlgjk_jax._src.checking import backend, exact
from dlgjk_jax._src.geometry.gjk_distance import DEFAULT_ITERATIONS
robot, pairs, chunk = pickle.load(open(sys.argv[1], "rb"))
lowered = exact.check_chunk.lower(
    jnp.zeros((chunk, robot.n_joints), jnp.float32), *exact.chunk_tables(robot, pairs),
    robot=robot, iterations=DEFAULT_ITERATIONS, block=chunk // 8,
    backend=backend.kernel_backend(),
)
start = time.perf_counter()
lowered.compile()
print(time.perf_counter() - start)
"""


def _text(res: dict) -> str:
    rows = [
        ("GJK queries/s, vmap(gjk) (float32)", f"{res['gjk_vmap_queries_per_s']:,.0f}"),
        ("GJK queries/s, gjk_batch (compacted)", f"{res['gjk_queries_per_s']:,.0f}"),
        ("GJK iterations per query, mean", f"{res['gjk_mean_iterations']:.2f}"),
        ("gjk_batch ns per query-iteration", f"{res['gjk_ns_per_query_iteration']:,.0f}"),
    ]
    if res.get("native_queries_per_s") is not None:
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
    if res.get("coal_model_queries_per_s") is not None:
        rows += [
            (
                "coal queries/s, Pinocchio computeDistances",
                f"{res['coal_model_queries_per_s']:,.0f}",
            ),
        ]
        if res.get("native_over_coal_model") is not None:
            rows += [
                ("ratio native / coal (computeDistances)", f"{res['native_over_coal_model']:.2f}x"),
                (
                    "ratio native check / coal (computeDistances)",
                    f"{res['native_check_over_coal_model']:.2f}x",
                ),
            ]
    if res.get("coal_queries_per_s") is not None:
        rows += [
            ("coal.distance queries/s (Python loop)", f"{res['coal_queries_per_s']:,.0f}"),
            ("ratio gjk_batch / coal", f"{res['gjk_over_coal']:.2f}x"),
            ("max |distance - coal| (m)", f"{res['max_abs_diff_vs_coal_m']:.2e}"),
        ]
    rows += [
        (f"exact_check states/s ({res['pair']})", f"{res['exact_check_states_per_s']:,.0f}"),
        ("exact_check compile time, cold (s)", f"{res['exact_check_compile_s']:.1f}"),
    ]
    if res.get("exact_check_over_coal") is not None:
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
