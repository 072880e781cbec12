"""States/s of the pure-JAX kernel (the GPU path and the fallback), distances and verdicts.

Runs `exact_check` (distances, two GJK rounds) and `exact_collides` (verdicts only:
check-mode GJK on the collider pairs whose bounds do not clear them) on the same
uniform states with `DLGJK_NATIVE=0`, in one process, after a warm-up call each, and
prints both rates, their ratio and the verdict differences (which must be 0).

    .venv/bin/python tools/pure_jax_rates.py [--robot example:baxter] [--states 4096] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="four_arm", help="four_arm, example:NAME or a file")
    parser.add_argument("--states", type=int, default=16384, help="uniform states")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    os.environ["DLGJK_NATIVE"] = "0"
    import numpy as np

    import dlgjk_jax

    robot = dlgjk_jax.load_robot(args.robot)
    rng = np.random.default_rng(0)
    q = rng.uniform(*robot.sample_range, (args.states, robot.n_joints)).astype(np.float32)
    out = {"robot": robot.name, "states": args.states, "kernel": dlgjk_jax.backend_info()["kernel"]}
    verdicts = {}
    for key, run in (
        ("exact_check", lambda: np.asarray(dlgjk_jax.exact_check(robot, q).collision)),
        ("exact_collides", lambda: dlgjk_jax.exact_collides(robot, q)),
    ):
        verdicts[key] = run()  # warm-up: trace and compile
        best = min(_seconds(run) for _ in range(2))
        out[f"{key}_states_per_s"] = args.states / best
    rates = out["exact_collides_states_per_s"], out["exact_check_states_per_s"]
    out["collides_over_check"] = rates[0] / rates[1]
    out["verdict_differences"] = int(np.sum(verdicts["exact_check"] != verdicts["exact_collides"]))
    if args.json:
        print(json.dumps(out))
    else:
        print(f"pure-JAX kernel ({out['kernel']}), {robot.name}, {args.states} uniform states")
        print(f"  exact_check     {out['exact_check_states_per_s']:12,.0f} states/s")
        print(f"  exact_collides  {out['exact_collides_states_per_s']:12,.0f} states/s")
        print(f"  ratio           {out['collides_over_check']:12.2f}x")
        print(f"  verdict differences {out['verdict_differences']}")
    return 1 if out["verdict_differences"] else 0


def _seconds(run) -> float:
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


if __name__ == "__main__":
    raise SystemExit(main())
