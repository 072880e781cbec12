"""First-call times of `exact_check` in a fresh process, without the compilation cache.

Each new batch size compiles once (`batching.padded_chunks` rounds sizes up to a few
buckets); this prints, per robot and batch size, the first call (trace and compile
included) and the second (steady state), so the cost a Python user meets without
`enable_compilation_cache()` is measured, not guessed.

    DLGJK_COMPILATION_CACHE=0 .venv/bin/python tools/first_calls.py [--robot four_arm] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="four_arm", help="four_arm, example:NAME or a file")
    parser.add_argument("--sizes", default="1000,5000,100", help="batch sizes, in order")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    os.environ.setdefault("DLGJK_COMPILATION_CACHE", "0")
    start = time.perf_counter()
    import dlgjk_jax

    out = {"import_s": time.perf_counter() - start, "kernel": None, "sizes": []}
    robot = dlgjk_jax.load_robot(args.robot)
    out["kernel"] = dlgjk_jax.backend_info()["kernel"]
    rng = np.random.default_rng(0)
    for n in (int(s) for s in args.sizes.split(",")):
        q = rng.uniform(*robot.sample_range, (n, robot.n_joints)).astype(np.float32)
        times = []
        for _ in range(2):
            start = time.perf_counter()
            dlgjk_jax.exact_check(robot, q)
            times.append(time.perf_counter() - start)
        out["sizes"].append({"states": n, "first_s": times[0], "second_s": times[1]})
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{robot.name}: import {out['import_s']:.1f} s, kernel {out['kernel']}, cache off")
    for row in out["sizes"]:
        print(
            f"  {row['states']:>7} states: first call {row['first_s']:.2f} s, "
            f"second {row['second_s'] * 1000:.0f} ms"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
