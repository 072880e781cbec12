"""Where `exact_check`'s time goes on Baxter (16,384 states, 289 collider pairs): the
vmapped collider poses alone, poses plus the sphere-and-capsule pair bounds, and the
whole `exact_check` (on the native backend: poses, then the fused per-state kernel of
`geometry.grouped`); each the best of 3 after a warm-up.

    .venv/bin/python tools/profile_exact_check.py [native|jax]   # the pair-bounds backend
"""

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import dlgjk_jax
from dlgjk_jax._src.checking import colliders, exact

BACKEND = sys.argv[1] if len(sys.argv) > 1 else "native"
STATES = 16384


def best(fn, *args):
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(3):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return min(times)


def main():
    robot = dlgjk_jax.load_robot("example:baxter")
    q = np.random.default_rng(0).uniform(*robot.sample_range, (STATES, robot.n_joints))
    q = jnp.asarray(q.astype(np.float32))
    col_a, col_b, _, _ = exact.chunk_tables(robot, robot.pairs)
    every = tuple(range(len(robot.colliders)))

    def poses(x):
        return colliders.collider_poses(robot, x, every)

    def poses_and_bounds(x):
        rot, trans = poses(x)
        return (rot, trans) + colliders.pair_bounds(robot, every, rot, trans, col_a, col_b, BACKEND)

    with_bounds = jax.jit(jax.vmap(poses_and_bounds))
    print(f"baxter, {STATES} states, {len(col_a)} collider pairs, bounds backend {BACKEND}")
    print(f"  poses                      {best(jax.jit(jax.vmap(poses)), q):.3f} s")
    print(f"  poses + pair bounds        {best(with_bounds, q):.3f} s")
    full = best(lambda x: exact.exact_check(robot, np.asarray(x)), q)
    print(f"  exact_check                {full:.3f} s ({STATES / full:,.0f} states/s)")


if __name__ == "__main__":
    main()
