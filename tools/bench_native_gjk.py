"""Queries per second of the native posed GJK kernel against its peers, in one run.

On the same four_arm collider pairs (every collider pair of every arm pair, at random
states; the queries of `exact_check` without its broadphase), in one process:

  * native:        `posed_gjk(..., backend="native")` (the XLA FFI kernel, all threads),
  * native check:  the same in check mode (`free_tolerance`: verdicts only),
  * jax gjk_batch: the pure-JAX `gjk_batch` on the posed points (gather + `pose_points`
                   inside the same jit, as `exact._check_chunk` does),
  * jax reference: `posed_gjk(..., backend="jax")` (vmapped `gjk`, no compaction),
  * coal:          coal's float64 `distance` on prebuilt hulls, one Python call per query
                   (on the first `--coal-states` states).

Poses are computed once beforehand (their cost is the same for every peer). Each timing
is the best of `--repeats` runs after one warm-up (compilation excluded).

    .venv/bin/python tools/bench_native_gjk.py [--states 16384] [--dtype float32]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import dlgjk_jax
from dlgjk_jax._src.checking.colliders import (
    collider_poses,
    collider_tables,
    pair_tables,
    pose_points,
    used_colliders,
)
from dlgjk_jax._src.checking.exact import certified_free, free_tolerance
from dlgjk_jax._src.geometry import native_library
from dlgjk_jax._src.geometry import posed as posed_mod
from dlgjk_jax._src.geometry.gjk_distance import gjk_batch


@dataclasses.dataclass(frozen=True)
class Timing:
    """One peer's best time over the benchmark's queries."""

    peer: str
    queries: int
    seconds: float
    """best wall-clock time of one run over `queries`, seconds."""

    @property
    def queries_per_second(self) -> float:
        return self.queries / self.seconds


@dataclasses.dataclass(frozen=True)
class NativeGJKBenchmark:
    """Speeds of the native kernel and its peers, and how their results agree."""

    machine: str
    threads: str
    dtype: str
    states: int
    collider_pairs: int
    timings: tuple[Timing, ...]
    verdict_mismatches: int
    """native vs jax gjk_batch: queries whose certified verdict differs."""
    max_distance_difference_m: float
    """native vs jax gjk_batch, over queries with finite distances, metres."""

    def to_json(self) -> str:
        record = dataclasses.asdict(self)
        for timing, row in zip(self.timings, record["timings"], strict=True):
            row["queries_per_second"] = timing.queries_per_second
        return json.dumps(record, indent=2)

    def __str__(self) -> str:
        fastest = {t.peer: t.queries_per_second for t in self.timings}
        native = fastest.get("native", float("nan"))
        lines = [
            f"posed GJK on four_arm: {self.states} states x {self.collider_pairs} collider "
            f"pairs, {self.dtype}",
            f"machine: {self.machine}; native threads: {self.threads}",
            f"{'peer':16s} {'queries':>9s} {'seconds':>9s} {'queries/s':>11s} {'native x':>9s}",
        ]
        for t in self.timings:
            lines.append(
                f"{t.peer:16s} {t.queries:9d} {t.seconds:9.3f} {t.queries_per_second:11.4g} "
                f"{native / t.queries_per_second:9.2f}"
            )
        lines.append(
            f"native vs jax gjk_batch: {self.verdict_mismatches} verdict mismatches, "
            f"max |distance difference| {self.max_distance_difference_m:.3g} m"
        )
        return "\n".join(lines)


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    return f"{model}, {os.cpu_count()} cores, jax {jax.__version__}"


def queries(robot, dtype, n_states, seed=0):
    """The posed queries: (table, col_a, rot_a, trans_a, col_b, rot_b, trans_b) as NumPy."""
    rng = np.random.default_rng(seed)
    lower, upper = robot.sample_range
    q = rng.uniform(lower, upper, (n_states, robot.n_joints)).astype(dtype)
    rot, trans = (np.asarray(x) for x in jax.jit(jax.vmap(lambda x: collider_poses(robot, x)))(q))
    col_a, col_b, _, _ = pair_tables(robot, robot.pairs)
    used = np.asarray(used_colliders(robot, robot.pairs))
    col_a, col_b = used[col_a].astype(np.int32), used[col_b].astype(np.int32)
    k = len(col_a)
    s, p = np.repeat(np.arange(n_states), k), np.tile(np.arange(k), n_states)
    ca, cb = col_a[p], col_b[p]
    table = collider_tables(robot)["points"].astype(dtype)
    return table, ca, rot[s, ca], trans[s, ca], cb, rot[s, cb], trans[s, cb]


def best_time(fn, args, repeats):
    jax.block_until_ready(fn(*args))  # compile and warm up
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return best, jax.tree.map(np.asarray, out)


def coal_time(ops, repeats):
    import coal

    from dlgjk_jax.judges import coal_hull

    table, ca, ra, ta, cb, rb, tb = (np.asarray(x, np.float64) for x in ops)
    hulls = [coal_hull(points) for points in table]
    pairs = [
        (hulls[int(a)], coal.Transform3s(r1, t1), hulls[int(b)], coal.Transform3s(r2, t2))
        for a, r1, t1, b, r2, t2 in zip(ca, ra, ta, cb, rb, tb, strict=True)
    ]
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for hull_a, pose_a, hull_b, pose_b in pairs:
            result.clear()
            coal.distance(hull_a, pose_a, hull_b, pose_b, request, result)
        best = min(best, time.perf_counter() - start)
    return best


def run(states: int, dtype, coal_states: int, repeats: int) -> NativeGJKBenchmark:
    if not native_library.native_available():
        raise SystemExit(native_library.native_unavailable_reason())
    robot = dlgjk_jax.load_robot("four_arm")
    ops = queries(robot, dtype, states)
    device_ops = [jnp.asarray(x) for x in ops]
    m = len(ops[1])
    k = m // states
    ft = free_tolerance(dtype)

    native = jax.jit(lambda *a: posed_mod.posed_gjk(*a, backend="native"))
    check = jax.jit(lambda *a: posed_mod.posed_gjk(*a, backend="native", free_tolerance=ft))
    reference = jax.jit(lambda *a: posed_mod.posed_gjk(*a, backend="jax"))

    @jax.jit
    def batch(table, ca, ra, ta, cb, rb, tb):
        return gjk_batch(pose_points(table[ca], ra, ta), pose_points(table[cb], rb, tb))

    timings, results = [], {}
    for peer, fn in (
        ("native", native),
        ("native check", check),
        ("jax gjk_batch", batch),
        ("jax reference", reference),
    ):
        seconds, results[peer] = best_time(fn, device_ops, repeats)
        timings.append(Timing(peer, m, seconds))
    n_coal = min(states, coal_states) * k
    coal_ops = [ops[0]] + [x[:n_coal] for x in ops[1:]]
    timings.append(Timing("coal", n_coal, coal_time(coal_ops, repeats)))

    ours, theirs = results["native"], results["jax gjk_batch"]
    free_ours = certified_free(ours.converged, ours.lower_bound, dtype)
    free_theirs = certified_free(theirs.converged, theirs.distance_lower_bound, dtype)
    finite = np.isfinite(theirs.distance)
    return NativeGJKBenchmark(
        machine=machine(),
        threads=os.environ.get("DLGJK_THREADS", f"all ({os.cpu_count()})"),
        dtype=np.dtype(dtype).name,
        states=states,
        collider_pairs=k,
        timings=tuple(timings),
        verdict_mismatches=int(np.sum(free_ours != free_theirs)),
        max_distance_difference_m=float(
            np.max(np.abs(ours.distance[finite] - theirs.distance[finite]))
        ),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--states", type=int, default=16384)
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--coal-states", type=int, default=2048, help="states coal runs on")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, help="DLGJK_THREADS for the native kernel")
    parser.add_argument("--json", help="also write the record to this file")
    args = parser.parse_args()
    if args.threads is not None:
        os.environ["DLGJK_THREADS"] = str(args.threads)
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    record = run(args.states, np.dtype(args.dtype), args.coal_states, args.repeats)
    print(record)
    if args.json:
        with open(args.json, "w") as f:
            f.write(record.to_json())


if __name__ == "__main__":
    main()
