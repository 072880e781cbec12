"""Per-state time of the Pinocchio judge's two collision verdicts, on the same states.

`PinocchioReference.collisions(q).any(1)` (every pair tested, each result read) and
`collides_any(q)` (stopping at a state's first colliding pair), on uniform states of
each example robot's original geometry, with the fraction of colliding states:

    .venv/bin/python tools/judge_times.py [--robots baxter pr2 talos] [--states 300] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def measure(name: str, states: int) -> dict:
    """{"robot", "pairs", "collisions_ms", "collides_any_ms", "colliding", "agree"}: ms per
    state of each verdict on `states` uniform states (seed 0) of `example:name`."""
    from dlgjk_jax._src.robots import examples
    from dlgjk_jax.judges import PinocchioReference

    robot = examples.example_robot(name)
    judge = PinocchioReference(robot, geometry="original")
    q = np.random.default_rng(0).uniform(*robot.sample_range, (states, robot.n_joints))
    start = time.perf_counter()
    every = judge.collisions(q).any(1)
    middle = time.perf_counter()
    first = judge.collides_any(q)
    stop = time.perf_counter()
    return {
        "robot": name,
        "pairs": len(judge.geometry.collisionPairs),
        "collisions_ms": (middle - start) / states * 1e3,
        "collides_any_ms": (stop - middle) / states * 1e3,
        "colliding": float(every.mean()),
        "agree": bool((every == first).all()),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["baxter", "pr2", "talos"])
    parser.add_argument("--states", type=int, default=300)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    rows = [measure(name, args.states) for name in args.robots]
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f"Pinocchio judge, original geometry, {args.states} uniform states, ms per state")
    for r in rows:
        print(
            f"  {r['robot']:<8} {r['pairs']:>5} pairs  collisions().any(1) "
            f"{r['collisions_ms']:.2f}  collides_any {r['collides_any_ms']:.2f}  "
            f"colliding {r['colliding']:.0%}  verdicts equal: {r['agree']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
