"""First-call compile times of the pure-JAX kernels under this process's XLA_FLAGS.

Times, in a fresh process with the pure-JAX kernels (`DLGJK_NATIVE=0`) and no
persistent cache, the first call of `exact_check` (four_arm, 64 states: one padded
batch) and of `signed_distances` (four_arm, 8 states), and the compile of `jnp.sum`
over the last two axes of a (4, 32, 27) float32 array (a small reduction the loop
emitters unroll); then `exact_check`'s steady-state time per call. Compare flag sets
by running it under each, as tests/conftest.py's `FAST_COMPILE` was chosen:

    .venv/bin/python tools/compile_times.py [--json]
    XLA_FLAGS="--xla_cpu_use_fusion_emitters=false --xla_backend_optimization_level=1" \\
        .venv/bin/python tools/compile_times.py
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def measure() -> dict[str, float]:
    """{name: seconds} of the first calls and the steady-state call (module docstring)."""
    os.environ["DLGJK_NATIVE"] = "0"
    os.environ["DLGJK_COMPILATION_CACHE"] = "0"
    import jax
    import jax.numpy as jnp
    import numpy as np

    import dlgjk_jax

    out = {}
    x = jnp.ones((4, 32, 27), jnp.float32)
    start = time.perf_counter()
    jax.jit(lambda a: jnp.sum(a, (1, 2))).lower(x).compile()
    out["reduction_compile_s"] = time.perf_counter() - start
    robot = dlgjk_jax.load_robot("four_arm")
    q = np.random.default_rng(0).uniform(robot.lower, robot.upper, (64, robot.n_joints))
    q = q.astype(np.float32)
    start = time.perf_counter()
    dlgjk_jax.exact_check(robot, q)
    out["exact_check_first_s"] = time.perf_counter() - start
    start = time.perf_counter()
    dlgjk_jax.signed_distances(robot, q[:8])
    out["signed_distances_first_s"] = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(3):
        dlgjk_jax.exact_check(robot, q)
    out["exact_check_call_s"] = (time.perf_counter() - start) / 3
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    times = measure()
    flags = os.environ.get("XLA_FLAGS", "")
    if args.json:
        print(json.dumps({"xla_flags": flags, **times}))
        return 0
    print(f"XLA_FLAGS={flags!r}")
    for name, seconds in times.items():
        print(f"  {name:26s} {seconds:8.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
