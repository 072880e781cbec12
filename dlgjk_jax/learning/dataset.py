"""Workspace datasets: every motor-grid state of an arm pair, checked exactly.

The paper's section 4.2.1 builds two sets per dual-manipulator system: Space-Col,
the full four-joint grid `[lift_a, shoulder_a, lift_b, shoulder_b]`, and DL-Train,
its reduction to `[Hvalue, shoulder_a, shoulder_b]` (every distinct lift
difference; 13,162,421 states per pair of `four_arm`). `build_dataset` enumerates
either grid (`grids.PairGrid`, integer motor-step indices), runs `exact_check`
on every state and stores, per state, the minimum distance and the collision verdict.

Long runs behave: chunks of states are written to memory-mapped `.npy` files in a
`*.partial` folder as they finish, with a per-chunk done flag, so a killed run
resumes where it stopped and produces the same bytes as an uninterrupted one
(each chunk is computed by the same compiled program on the same input). Memory is
bounded by the chunk size. Chunks are spread over JAX processes (`jax.distributed`,
chunk c goes to process c mod process_count; the output folder must be shared) and
each chunk's batch is sharded over the process's local devices.

The finished dataset is one `.npz` file (NumPy's zip of `.npy` arrays) holding
`distance` (grid shape, float32 or float16, metres), `collision` (grid shape, bool)
and `metadata` (a JSON string: robot name and fingerprint, pair, grid, units,
package version, GJK settings, error bound, wall time, array checksums).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import shutil
import time
from typing import Callable

import numpy as np

from ..robots.types import Robot
from .grids import Axis, PairGrid, check_reduction, dl_train_grid, space_col_grid

FORMAT = "dlgjk-dataset"
FORMAT_VERSION = 1
DEFAULT_CHUNK = 65536
"""States per chunk (a resume unit and the memory bound: a few MB per chunk)."""
FLOAT16_RELATIVE_ERROR = 2.0**-11
"""float16 rounding to nearest: |d16 - d| <= 2^-11 |d| (normal range), <= 2^-25 m below."""


class DatasetError(ValueError):
    """A dataset file is missing, corrupted, or does not belong to the given robot."""


@dataclasses.dataclass(frozen=True)
class Dataset:
    """An exactly checked workspace grid of one arm pair."""

    distance: np.ndarray
    """(grid.shape) minimum distance of the pair's colliders, metres (0 when colliding)."""
    collision: np.ndarray
    """(grid.shape) bool verdict of `exact_check` (True: colliding or not certified)."""
    grid: PairGrid
    metadata: dict
    path: pathlib.Path

    @property
    def distance_error_bound(self) -> float:
        """Absolute part (m) of the bound on |stored - true distance| (non-colliding)."""
        return float(self.metadata["distance_error_bound_m"])

    @property
    def distance_relative_error(self) -> float:
        """Relative part of that bound: |error| <= abs + rel * distance."""
        return float(self.metadata["distance_relative_error"])

    def free(self, margin: float = 0.0) -> np.ndarray:
        """(grid.shape) bool: certified free with more than `margin` metres of clearance.

        Uses the stored distance less its error bound, so a True is never optimistic.
        """
        d = self.distance.astype(np.float64)
        lower = d * (1 - self.distance_relative_error) - self.distance_error_bound
        return ~self.collision & (lower > margin)

    def reduced(self) -> np.ndarray:
        """(N, 3) float32 `[Hvalue (m), shoulder_a (rad), shoulder_b (rad)]` of all states
        in C order (DL-Train), or of all Space-Col states' reductions."""
        return self.grid.reduced(np.arange(self.grid.size)).astype(np.float32)


def dataset_path(out_dir, robot: Robot, pair, *, space_col: bool = False) -> pathlib.Path:
    """Where `build_dataset` writes a pair's dataset: `OUT/ROBOT_PAIR_KIND.npz`."""
    grid = (space_col_grid if space_col else dl_train_grid)(robot, pair)
    return pathlib.Path(out_dir) / f"{robot.name}_{'-'.join(grid.pair)}_{grid.kind}.npz"


def _error_bound(robot: Robot, dtype: str, tolerance_eps: float) -> tuple[float, float]:
    """(absolute m, relative) bound on the stored distance's error: GJK's duality-gap
    tolerance at the largest coordinate any collider point can reach plus its relative
    gap criterion, and float16 rounding if used."""
    from ..geometry.gjk_distance import RELATIVE_GAP_EPS
    from ..robots.kinematics import reach_bound

    eps32 = float(np.finfo(np.float32).eps)
    reach = reach_bound(robot)
    absolute = tolerance_eps * eps32 * max(1.0, reach)
    relative = RELATIVE_GAP_EPS * eps32
    if dtype == "float16":
        absolute += 2.0**-25  # subnormal range
        relative += FLOAT16_RELATIVE_ERROR
    return absolute, relative


def _config(robot: Robot, grid: PairGrid, chunk_size: int, dtype: str) -> dict:
    from .. import __version__
    from ..checking.exact import free_tolerance
    from ..geometry.gjk_distance import DEFAULT_ITERATIONS, RELATIVE_GAP_EPS, TOLERANCE_EPS

    absolute, relative = _error_bound(robot, dtype, TOLERANCE_EPS)
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "robot": robot.name,
        "robot_fingerprint": robot.fingerprint,
        "pair": "-".join(grid.pair),
        "grid": grid.to_dict(),
        "states": grid.size,
        "chunk_size": int(chunk_size),
        "distance_dtype": dtype,
        "units": {"distance": "m", "Hvalue": "m", "lift": "m", "shoulder": "rad"},
        "dlgjk_version": __version__,
        "gjk": {
            "iterations": DEFAULT_ITERATIONS,
            "tolerance_eps": TOLERANCE_EPS,
            "relative_gap_eps": RELATIVE_GAP_EPS,
            "compute_dtype": "float32",
            "free_tolerance_m": free_tolerance(np.float32),
        },
        "distance_error_bound_m": absolute,
        "distance_relative_error": relative,
    }


def _open(path: pathlib.Path, dtype, shape, create: bool):
    if create:
        return np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)
    arr = np.load(path, mmap_mode="r+")
    if arr.dtype != np.dtype(dtype) or arr.shape != tuple(shape):
        raise DatasetError(
            f"{path}: partial file has {arr.dtype} {arr.shape}, expected {dtype} {shape}"
        )
    return arr


def build_dataset(
    robot: Robot,
    pair,
    out_dir,
    *,
    space_col: bool = False,
    chunk_size: int = DEFAULT_CHUNK,
    distance_dtype: str = "float32",
    check_samples: int = 100_000,
    restart: bool = False,
    progress: bool = True,
    on_chunk: Callable[[int, int], None] | None = None,
) -> pathlib.Path:
    """Check every grid state of an arm pair exactly and write the dataset.

    Args:
      robot: the robot; its joint limits and steps define the grid.
      pair: the arm pair, `"LF-RF"` or `("LF", "RF")`.
      out_dir: output folder (created); see `dataset_path` for the file name.
      space_col: enumerate the full four-joint Space-Col grid instead of DL-Train.
      chunk_size: states per chunk (resume unit, memory bound).
      distance_dtype: `"float32"` or `"float16"` (smaller; error bound in metadata).
      check_samples: random Space-Col states on which the DL-Train reduction is
        verified before the run (`grids.check_reduction`); 0 skips it.
      restart: discard a partial run with other settings instead of failing.
      progress: show a tqdm progress bar.
      on_chunk: called as `on_chunk(done_chunks, total_chunks)` after each chunk.

    Returns:
      Path of the `.npz` file (written by process 0 once every chunk is done).

    Raises:
      ReductionError: the reduction check fails.
      DatasetError: a partial run with different settings exists (and not `restart`).
    """
    import jax

    if distance_dtype not in ("float32", "float16"):
        raise ValueError(f"distance_dtype must be 'float32' or 'float16', got {distance_dtype!r}")
    grid = (space_col_grid if space_col else dl_train_grid)(robot, pair)
    final = dataset_path(out_dir, robot, pair, space_col=space_col)
    partial = final.with_suffix(".partial")
    config = _config(robot, grid, chunk_size, distance_dtype)
    n_chunks = -(-grid.size // chunk_size)
    proc, n_proc = jax.process_index(), jax.process_count()

    _prepare_partial(partial, config, grid.size, n_chunks, restart=restart, writer=proc == 0)
    _barrier("dlgjk-dataset-open")

    reduction_file = partial / "reduction.json"
    if check_samples and not reduction_file.exists() and proc == 0:
        reduction_file.write_text(
            json.dumps(
                check_reduction(robot, pair, samples=check_samples, chunk_size=chunk_size)._asdict()
            )
        )
    distance = _open(partial / "distance.npy", distance_dtype, (grid.size,), False)
    collision = _open(partial / "collision.npy", np.bool_, (grid.size,), False)
    done = _open(partial / "done.npy", np.bool_, (n_chunks,), False)
    timing_file = partial / f"elapsed.{proc}.json"

    mine = [c for c in range(n_chunks) if c % n_proc == proc]
    arrays = (distance, collision, done)
    _run_chunks(robot, grid, mine, arrays, chunk_size, timing_file, progress, on_chunk)
    _barrier("dlgjk-dataset-done")
    if proc != 0:
        return final
    if not done.all():
        raise DatasetError(
            f"{partial}: {int((~done).sum())} chunks were not computed by any process"
        )

    _write_final(final, partial, grid, config, distance, collision, n_proc)
    return final


def _prepare_partial(partial, config: dict, size: int, n_chunks: int, *, restart, writer):
    """Create the `.partial` folder of a run (memory-mapped arrays and its settings),
    or keep an existing one with the same settings (resume)."""
    config_file = partial / "config.json"
    fresh = not config_file.exists()
    if not fresh:
        old = json.loads(config_file.read_text())
        changed = [k for k in config if old.get(k) != config[k]]
        if changed and not restart:
            raise DatasetError(
                f"{partial}: a partial run with other settings exists (differs in "
                f"{', '.join(changed)}); delete it or pass restart=True (--restart)"
            )
        if changed:
            shutil.rmtree(partial)
            fresh = True
    if fresh and writer:
        partial.mkdir(parents=True, exist_ok=True)
        _open(partial / "distance.npy", config["distance_dtype"], (size,), True)
        _open(partial / "collision.npy", np.bool_, (size,), True)
        _open(partial / "done.npy", np.bool_, (n_chunks,), True)
        config_file.write_text(json.dumps(config, indent=1))


def _run_chunks(robot, grid, mine, arrays, chunk_size, timing_file, progress, on_chunk):
    """Check this process's chunks not yet done, each written to disk before it is
    marked done (a killed run resumes from the marks)."""
    from tqdm.auto import tqdm

    from ..checking.exact import exact_check

    distance, collision, done = arrays
    elapsed = json.loads(timing_file.read_text())["s"] if timing_file.exists() else 0.0
    sizes = {c: min(chunk_size, grid.size - c * chunk_size) for c in mine}
    bar = tqdm(
        total=sum(sizes.values()),
        initial=sum(sizes[c] for c in mine if done[c]),
        unit="state",
        unit_scale=True,
        desc=f"{grid.kind} {'-'.join(grid.pair)}",
        disable=not progress,
        smoothing=0.05,
    )
    for c in [c for c in mine if not done[c]]:
        start = time.perf_counter()
        flat = np.arange(c * chunk_size, min((c + 1) * chunk_size, grid.size))
        res = exact_check(
            robot, grid.configurations(robot, flat), pairs=[grid.pair], chunk_size=chunk_size
        )
        distance[flat[0] : flat[-1] + 1] = res.distance.astype(distance.dtype)
        collision[flat[0] : flat[-1] + 1] = res.collision
        distance.flush()
        collision.flush()
        done[c] = True  # only after the chunk's data is on disk
        done.flush()
        elapsed += time.perf_counter() - start
        timing_file.write_text(json.dumps({"s": elapsed}))
        bar.update(len(flat))
        if on_chunk is not None:
            on_chunk(int(done.sum()), len(done))
    bar.close()


def _write_final(final, partial, grid, config, distance, collision, n_proc) -> None:
    """Write the `.npz` (arrays, metadata with checksums) and remove the partial run."""
    import jax

    reduction_file = partial / "reduction.json"
    wall = sum(json.loads(f.read_text())["s"] for f in partial.glob("elapsed.*.json"))
    meta = dict(config)
    meta.update(
        {
            "wall_time_s": wall,
            "states_per_s": grid.size / wall if wall > 0 else None,
            "processes": n_proc,
            "devices": jax.device_count(),
            "reduction_check": json.loads(reduction_file.read_text())
            if reduction_file.exists()
            else None,
            "collision_fraction": float(np.mean(collision)),
            "sha256": {"distance": _sha256(distance), "collision": _sha256(collision)},
        }
    )
    tmp = final.with_suffix(".tmp.npz")
    np.savez(
        tmp,
        distance=distance.reshape(grid.shape),
        collision=collision.reshape(grid.shape),
        metadata=np.array(json.dumps(meta)),
    )
    os.replace(tmp, final)
    shutil.rmtree(partial)


def _barrier(name: str) -> None:
    import jax

    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


def _sha256(arr: np.ndarray) -> str:
    h = hashlib.sha256()
    flat = arr.reshape(-1)
    for start in range(0, flat.size, 1 << 24):
        h.update(np.ascontiguousarray(flat[start : start + (1 << 24)]).tobytes())
    return h.hexdigest()


def load_dataset(path, robot: Robot | None = None) -> Dataset:
    """Read a dataset written by `build_dataset`, verifying it.

    Args:
      path: the `.npz` file.
      robot: if given, the dataset must have been built for this robot (same
        fingerprint).

    Raises:
      DatasetError: missing or corrupted file (bad zip, checksum or shapes), or a
        fingerprint that differs from the robot's.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such dataset file")
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["metadata"]))
            distance, collision = f["distance"], f["collision"]
    except Exception as err:  # zip, CRC, header or JSON damage
        raise DatasetError(
            f"{path}: not a readable dataset file ({type(err).__name__}: {err})"
        ) from err
    if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{path}: not a {FORMAT} v{FORMAT_VERSION} file (metadata format field)")
    if robot is not None and meta["robot_fingerprint"] != robot.fingerprint:
        raise DatasetError(
            f"{path}: built for robot {meta['robot']!r} with fingerprint "
            f"{meta['robot_fingerprint'][:12]}..., but robot {robot.name!r} ({robot.source}) has "
            f"fingerprint {robot.fingerprint[:12]}...: the robot description changed, rebuild it"
        )
    g = meta["grid"]
    axes = tuple(Axis(**a) for a in g["axes"])
    pair = tuple(g["pair"].split("-"))
    if robot is not None:
        grid = (space_col_grid if g["kind"] == "space-col" else dl_train_grid)(robot, pair)
    else:
        counts = (axes[0].count, axes[2].count) if g["kind"] == "space-col" else (0, 0)
        grid = PairGrid(
            kind=g["kind"], pair=pair, axes=axes, joints=(-1, -1, -1, -1), lift_counts=counts
        )
    if grid.axes != axes or distance.shape != grid.shape or collision.shape != grid.shape:
        raise DatasetError(f"{path}: arrays {distance.shape} do not match the grid {grid.shape}")
    for name, arr in (("distance", distance), ("collision", collision)):
        if _sha256(arr) != meta["sha256"][name]:
            raise DatasetError(
                f"{path}: checksum of {name!r} does not match its metadata (corrupted)"
            )
    return Dataset(distance=distance, collision=collision, grid=grid, metadata=meta, path=path)
