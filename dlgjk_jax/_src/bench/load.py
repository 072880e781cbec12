"""`dlgjk bench load`: how long loading a robot takes, the first time and from the cache.

Each load runs in a fresh Python process (`python -m dlgjk_jax._src.bench.load`), as a
user's program would, and times `load_robot` there (the interpreter's and JAX's import
aside). The first load gets an empty cache folder (`DLGJK_CACHE_DIR`): it reads the
meshes, cuts the decomposed ones into pieces and compiles the load-time survey. The
later loads share that folder: they read the pieces (`geometry/piece_cache.py`) and
the compiled survey from it. The same is measured with one hull per mesh
(`geometry="hull"`), side by side, when the robot's options ask for pieces.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from .result import BenchResult


@dataclasses.dataclass(frozen=True)
class LoadResult(BenchResult):
    """`bench_load`'s figures, one row per geometry."""

    robot: str
    loads: int
    """Loads from the cache, after the first."""
    rows: list
    """Per geometry: {"geometry", "first_s", "cached_s" (median), "cached_max_s",
    "colliders", "collider_pairs"}."""

    def text(self) -> str:
        lines = [f"dlgjk bench load: {self.robot}, a fresh process per load, "
                 f"1 empty-cache load + {self.loads} from the cache"]  # fmt: skip
        head = f"  {'geometry':<12} {'first':>8} {'cached':>8} {'max':>8} {'colliders':>10} pairs"
        lines.append(head)
        for r in self.rows:
            lines.append(
                f"  {r['geometry']:<12} {r['first_s']:>7.2f}s {r['cached_s']:>7.2f}s "
                f"{r['cached_max_s']:>7.2f}s {r['colliders']:>10,} {r['collider_pairs']:,}"
            )
        return "\n".join(lines)


def bench_load(robot: str, options: dict, *, loads: int = 3) -> LoadResult:
    """Time `load_robot(robot, **options)` in fresh processes (module docstring).

    Args:
      robot: a robot name or path, as `load_robot` takes it.
      options: `load_robot`'s URDF options (JSON-serialisable).
      loads: loads from the cache after the first (>= 1).
    """
    geometries = [options.get("geometry", "hull")]
    if geometries[0] != "hull":
        geometries.append("hull")
    rows = []
    for geometry in geometries:
        spec = {"robot": robot, "options": {**options, "geometry": geometry}}
        with tempfile.TemporaryDirectory(prefix="dlgjk-load-") as folder:
            first = _load_in_child(spec, folder)
            cached = [_load_in_child(spec, folder) for _ in range(loads)]
        seconds = [c["seconds"] for c in cached]
        rows.append({"geometry": geometry, "first_s": first["seconds"],
                     "cached_s": float(np.median(seconds)), "cached_max_s": max(seconds),
                     "colliders": first["colliders"],
                     "collider_pairs": first["collider_pairs"]})  # fmt: skip
    return LoadResult(robot=robot, loads=loads, rows=rows)


def _load_in_child(spec: dict, folder: str) -> dict:
    """{"seconds", "colliders", "collider_pairs"} of one load in a fresh process whose
    cache folder is `folder`."""
    env = {**os.environ, "DLGJK_CACHE_DIR": folder}
    env.pop("DLGJK_COMPILATION_CACHE", None)
    run = subprocess.run([sys.executable, "-m", __name__, json.dumps(spec)], env=env,
                         capture_output=True, text=True)  # fmt: skip
    if run.returncode != 0:
        last = (run.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"bench load: the child process failed: {last}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def _child(spec: dict) -> dict:
    import warnings

    import dlgjk_jax

    dlgjk_jax.enable_compilation_cache()  # as `dlgjk` does
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the load-time survey's warning is not timed apart
        robot = dlgjk_jax.load_robot(spec["robot"], **spec["options"])
    seconds = time.perf_counter() - start
    return {"seconds": seconds, "colliders": len(robot.colliders),
            "collider_pairs": robot.n_collider_pairs}  # fmt: skip


if __name__ == "__main__":
    print(json.dumps(_child(json.loads(sys.argv[1]))))
