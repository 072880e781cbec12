"""Why `Guard.allow` is slower paced at 50 Hz than back to back: each step of it, and a
2 us NumPy call, timed right after a busy-wait of 0 ms and of 20 ms (100 commands each,
four_arm, uniform commands). On the 2-core KVM machine the project develops on, every
step, however small, costs hundreds of microseconds after 20 ms away from it: the
caches and predictors have gone cold (docs/benchmarks.md, the soak).

    .venv/bin/python tools/profile_paced_latency.py
"""

import time

import numpy as np

import dlgjk_jax
from dlgjk_jax._src.checking.limits import invalid_values, wrap_continuous
from dlgjk_jax._src.learning.guard import Guard


def main():
    robot = dlgjk_jax.load_robot("four_arm")
    guard = Guard.pretrained(robot)
    rng = np.random.default_rng(0)
    commands = rng.uniform(robot.lower, robot.upper, (150, robot.n_joints)).astype(np.float32)
    every = np.ones(len(robot.pairs), bool)
    steps = {
        "Guard.allow": guard.allow,
        "wrap_continuous": lambda q: wrap_continuous(robot, q),
        "invalid_values": lambda q: invalid_values(robot, q).any(),
        "first level": guard._first,
        "exact step": lambda q: guard._kernel(q, every),
        "30x30 NumPy matvec": lambda q: np.ones(30, np.float32) @ np.ones((30, 30), np.float32),
    }
    for q in commands[:50]:
        guard.allow(q)
    print(f"exact step: {guard.exact_step}")
    for gap in (0.0, 0.02):
        for name, step in steps.items():
            lat = []
            for q in commands[50:]:
                until = time.perf_counter() + gap
                while time.perf_counter() < until:
                    pass
                start = time.perf_counter()
                step(q)
                lat.append(time.perf_counter() - start)
            p50, p99 = np.percentile(np.array(lat) * 1e6, [50, 99])
            print(f"after {gap * 1e3:4.0f} ms  {name:<20} p50 {p50:6.0f} us  p99 {p99:6.0f} us")


if __name__ == "__main__":
    main()
