"""Profile of one GJK iteration's parts, vmapped over 65,536 lanes (docs/benchmarks.md,
"Speed levers"): a support point of a 30-vertex point set in several formulations, and
the sub-algorithm, in ns per lane. Run: python tools/profile_gjk_parts.py"""

import time

import jax
import jax.numpy as jnp
import numpy as np

from dlgjk_jax._src.geometry import gjk_distance as gjk
from dlgjk_jax._src.geometry import support

M = 65536
rng = np.random.default_rng(0)
points = jnp.asarray(rng.normal(size=(M, 30, 3)), jnp.float32)
simplex = jnp.asarray(rng.normal(size=(M, 4, 3)), jnp.float32)
direction = jnp.asarray(rng.normal(size=(M, 3)), jnp.float32)
mask = jnp.ones((M, 4), bool)


def report(name, f, *args):
    f = jax.jit(f)
    jax.block_until_ready(f(*args))
    start = time.perf_counter()
    for _ in range(5):
        jax.block_until_ready(f(*args))
    print(f"{name}: {(time.perf_counter() - start) / 5 / M * 1e9:.0f} ns/lane", flush=True)


def scores(p, d):
    return p[:, 0] * d[0] + p[:, 1] * d[1] + p[:, 2] * d[2]


def argmax_by_max(p, d):
    s = scores(p, d)
    return jnp.min(jnp.where(s == jnp.max(s), jnp.arange(p.shape[0]), p.shape[0]))


def unrolled(p, d):
    best, j, point = scores(p[:1], d)[0], jnp.int32(0), p[0]
    for k in range(1, p.shape[0]):
        s = scores(p[k : k + 1], d)[0]
        better = s > best
        best, j, point = (
            jnp.where(better, s, best),
            jnp.where(better, k, j),
            jnp.where(better, p[k], point),
        )
    return j, point


report(
    "support: argmax + one-hot pick (the kernel's)", jax.vmap(support.support), points, direction
)
report("support: argmax only", jax.vmap(lambda p, d: jnp.argmax(scores(p, d))), points, direction)
report("support: max only", jax.vmap(lambda p, d: jnp.max(scores(p, d))), points, direction)
report("support: argmax as max + min", jax.vmap(argmax_by_max), points, direction)
report("support: unrolled select chain", jax.vmap(unrolled), points, direction)
lanes_minor = (jnp.transpose(points, (1, 2, 0)), direction.T)
report(
    "support: unrolled, lanes minor",
    jax.vmap(unrolled, in_axes=(2, 1), out_axes=(0, 1)),
    *lanes_minor,
)
report("sub-algorithm (8 faces)", jax.vmap(gjk.nearest_on_simplex), simplex, mask)
