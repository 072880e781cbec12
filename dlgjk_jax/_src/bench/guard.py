"""`dlgjk bench guard`: the latency of one `Guard.allow` command, back to back (the 50 Hz
soak is `soak.py`)."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from ..checking import exact
from ..learning.grids import dl_train_grid
from ..learning.guard import Guard
from ..robots.types import Robot, is_scene_pair
from .result import BenchResult


@dataclasses.dataclass(frozen=True)
class GuardResult(BenchResult):
    """`bench_guard`'s figures: `Guard.allow` latency percentiles (us) and allowed share per
    kind of command, and `exact_check` on one state."""

    robot: str
    commands: int
    exact_step: str
    uniform: dict[str, Any]
    near_contact: dict[str, Any]
    exact_check_single: dict[str, Any]

    def text(self) -> str:
        return _text(self.to_json())


def bench_guard(robot: Robot, *, commands: int = 2000, seed: int = 0) -> GuardResult:
    """Latency of `Guard.allow` for single commands (the paper's 50 Hz mode), after
    warm-up, on uniformly random commands and on commands near contact (grid states
    of each pair moved off the grid), side by side with a single-state `exact_check`."""

    rng = np.random.default_rng(seed)
    guard = Guard.pretrained(robot)
    uniform = rng.uniform(robot.lower, robot.upper, (commands, robot.n_joints))
    near = []
    for pair in guard.pairs:
        if is_scene_pair(pair):  # no grid: its states come with the uniform ones
            continue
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
    return GuardResult.from_figures(out)


def _text(res: dict) -> str:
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
