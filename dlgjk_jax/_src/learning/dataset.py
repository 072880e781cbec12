"""Workspace datasets: every motor-grid state of an arm pair, checked exactly.

The paper's section 4.2.1 builds two sets per dual-manipulator system: Space-Col,
the full four-joint grid `[lift_a, shoulder_a, lift_b, shoulder_b]`, and DL-Train,
its reduction to `[Hvalue, shoulder_a, shoulder_b]` (every distinct lift
difference; 13,162,421 states per pair of `four_arm`). `build_dataset` enumerates
either grid (`grids.PairGrid`, integer motor-step indices), runs `exact_check`
on every state and stores, per state, the minimum distance and the collision verdict.

Long runs behave: each chunk of states is written, as it finishes, to its own file
in a `*.partial` folder (`partial_run`: atomic writes, one lock per process index),
so a killed run resumes where it stopped and produces the same bytes as an
uninterrupted one (each chunk is computed by the same compiled program on the same
input). Memory is bounded by the chunk size. Chunks are spread over JAX processes
(`jax.distributed`, chunk c goes to process c mod process_count; the output folder
must be shared; see docs/distributed.md) and each chunk's batch is sharded over the
process's local devices.

The finished dataset is one `.npz` file (NumPy's zip of `.npy` arrays) holding
`distance` (grid shape, float32 or float16, metres), `collision` (grid shape, bool)
and `metadata` (a JSON string: robot name and fingerprint, pair, grid, units,
package version, GJK settings, error bound, wall time, array checksums).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import shutil
import time
from typing import Callable

import numpy as np

from .._version import __version__
from ..checking.exact import exact_check, free_tolerance
from ..geometry.gjk_distance import DEFAULT_ITERATIONS, RELATIVE_GAP_EPS, TOLERANCE_EPS
from ..robots.kinematics import reach_bound
from ..robots.types import Robot
from . import partial_run
from .grids import Axis, PairGrid, check_reduction, dl_train_grid, space_col_grid
from .partial_run import DatasetError

FORMAT = "dlgjk-dataset"
FORMAT_VERSION = 1
DEFAULT_CHUNK = 65536
"""States per chunk (a resume unit and the memory bound: a few MB per chunk)."""
FLOAT16_RELATIVE_ERROR = 2.0**-11
"""float16 rounding to nearest: |d16 - d| <= 2^-11 |d| (normal range), <= 2^-25 m below."""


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

    eps32 = float(np.finfo(np.float32).eps)
    reach = reach_bound(robot)
    absolute = tolerance_eps * eps32 * max(1.0, reach)
    relative = RELATIVE_GAP_EPS * eps32
    if dtype == "float16":
        absolute += 2.0**-25  # subnormal range
        relative += FLOAT16_RELATIVE_ERROR
    return absolute, relative


def _config(robot: Robot, grid: PairGrid, chunk_size: int, dtype: str) -> dict:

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

    Under `jax.distributed` every process calls it with the same arguments (the output
    folder shared); chunk c is computed by process c mod process_count.

    Args:
      robot: the robot; its joint limits and steps define the grid.
      pair: the arm pair, `"LF-RF"` or `("LF", "RF")`.
      out_dir: output folder (created); see `dataset_path` for the file name.
      space_col: enumerate the full four-joint Space-Col grid instead of DL-Train.
      chunk_size: states per chunk (resume unit, memory bound).
      distance_dtype: `"float32"` or `"float16"` (smaller; error bound in metadata).
      check_samples: random Space-Col states on which the DL-Train reduction is
        verified before the run (`grids.check_reduction`); 0 skips it.
      restart: discard the partial run a killed run left (any settings) and start over.
      progress: show a tqdm progress bar.
      on_chunk: called as `on_chunk(done_chunks, total_chunks)` after each chunk this
        process computes.

    Returns:
      Path of the `.npz` file (written by process 0 once every chunk is done; it
      exists when any process returns).

    Raises:
      ReductionError: the reduction check fails.
      DatasetError: a partial run with different settings, or a damaged one, exists
        (and not `restart`).
      LockedError: another run with this process index builds the dataset now.
      ConnectionError: under `jax.distributed`, another process of the job failed.
    """
    import jax

    if distance_dtype not in ("float32", "float16"):
        raise ValueError(f"distance_dtype must be 'float32' or 'float16', got {distance_dtype!r}")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    grid = (space_col_grid if space_col else dl_train_grid)(robot, pair)
    final = dataset_path(out_dir, robot, pair, space_col=space_col)
    partial = partial_run.partial_folder(final)
    config = _config(robot, grid, chunk_size, distance_dtype)
    proc, n_proc = jax.process_index(), jax.process_count()
    sizes = [min(chunk_size, grid.size - start) for start in range(0, grid.size, chunk_size)]

    with partial_run.process_lock(final, proc):
        if proc == 0:
            partial_run.prepare(partial, config, restart=restart)
            _check_reduction(robot, pair, partial, check_samples, chunk_size)
        _barrier("dlgjk-dataset-open")
        if proc != 0:
            partial_run.check_config(partial, config)
        mine = [c for c in range(len(sizes)) if c % n_proc == proc]
        _run_chunks(robot, grid, partial, mine, sizes, distance_dtype, progress, on_chunk)
        _barrier("dlgjk-dataset-done")
        if proc == 0:
            _write_final(final, partial, grid, config, sizes)
        _barrier("dlgjk-dataset-written")
    return final


def _check_reduction(robot, pair, partial, samples: int, chunk_size: int) -> None:
    """Run the DL-Train reduction check once per partial run (`reduction.json`)."""
    record = partial / "reduction.json"
    if samples and partial_run.read_record(record) is None:
        report = check_reduction(robot, pair, samples=samples, chunk_size=chunk_size)
        partial_run.write_record(record, report._asdict())


def _run_chunks(robot, grid, partial, mine, sizes, dtype, progress, on_chunk) -> None:
    """Check this process's chunks not yet done; each chunk's file appears only once
    its data is on disk (a killed run resumes from the files)."""
    import jax
    from tqdm.auto import tqdm

    chunk_size = sizes[0]
    files = [partial_run.chunk_file(partial, c) for c in range(len(sizes))]
    todo = [c for c in mine if not partial_run.chunk_done(files[c], sizes[c], dtype)]
    done = sum(f.exists() for f in files) - sum(files[c].exists() for c in todo)
    timing_file = partial / f"elapsed.{jax.process_index()}.json"
    elapsed = (partial_run.read_record(timing_file) or {}).get("s", 0.0)
    bar = tqdm(
        total=sum(sizes[c] for c in mine),
        initial=sum(sizes[c] for c in mine) - sum(sizes[c] for c in todo),
        unit="state",
        unit_scale=True,
        desc=f"{grid.kind} {'-'.join(grid.pair)}",
        disable=not progress,
        smoothing=0.05,
    )
    for c in todo:
        start = time.perf_counter()
        flat = np.arange(c * chunk_size, c * chunk_size + sizes[c])
        res = exact_check(
            robot, grid.configurations(robot, flat), pairs=[grid.pair], chunk_size=chunk_size
        )
        partial_run.write_chunk(files[c], res.distance.astype(dtype), res.collision)
        elapsed += time.perf_counter() - start
        partial_run.write_record(timing_file, {"s": elapsed})
        done += 1
        bar.update(sizes[c])
        if on_chunk is not None:
            on_chunk(done, len(sizes))
    bar.close()


def _write_final(final, partial, grid, config, sizes) -> None:
    """Process 0: write the `.npz` (arrays, metadata with checksums) from the chunk
    files, then remove the partial run."""
    import jax

    files = [partial_run.chunk_file(partial, c) for c in range(len(sizes))]
    missing = [c for c, f in enumerate(files) if not f.exists()]
    if missing:
        raise DatasetError(
            f"{partial}: {len(missing)} chunks (first: {missing[0]}) were not computed by any "
            "process (did every process of the job run?)"
        )
    wall = 0.0
    for record in partial.glob("elapsed.*.json"):
        wall += (partial_run.read_record(record) or {}).get("s", 0.0)
    meta = dict(config)
    meta.update(
        {
            "wall_time_s": wall,
            "states_per_s": grid.size / wall if wall > 0 else None,
            "processes": jax.process_count(),
            "devices": jax.device_count(),
            "devices_per_process": jax.local_device_count(),
            "reduction_check": partial_run.read_record(partial / "reduction.json"),
        }
    )
    partial_run.write_dataset_npz(
        final, grid.shape, list(zip(files, sizes, strict=True)), config["distance_dtype"], meta
    )
    shutil.rmtree(partial)


def _barrier(name: str) -> None:
    """Wait until every JAX process reaches the barrier `name` (no-op for one process)."""
    import jax

    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        try:
            multihost_utils.sync_global_devices(name)
        except Exception as err:  # a peer died: Gloo or the coordination service fails
            raise ConnectionError(
                f"process {jax.process_index()} of {jax.process_count()}: not every process of "
                f"the job reached {name!r} ({str(err).splitlines()[0][:300]}); the chunks done "
                "so far are kept: rerun the whole job to resume"
            ) from err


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
