"""The `*.partial` folder of a dataset build: what a killed run leaves, and resumes from.

Layout of `OUT/NAME.partial/` (NAME is the dataset file's name without `.npz`):

- `config.json`: the run's settings (`dataset._config`), written first, by process 0;
- `chunks/CCCCCC.npz`: the distance and collision arrays of chunk C, one file per
  chunk; a chunk is done when its file exists and reads back whole;
- `elapsed.P.json`: compute seconds of process P so far;
- `reduction.json`: the result of the DL-Train reduction check.

Every file here is written by `files.atomic_write` / `files.atomic_path` (temporary
file, fsync, rename), so a process killed at any point leaves either no file or a
complete one. A chunk file appears only after its data is on disk: its existence is
the done flag, and no flag can be set before the data it vouches for. Each chunk is
written by exactly one process to its own file, so processes on several hosts sharing
the folder (NFS and the like) never write the same bytes, the same page, or the same
file. A file damaged later (a disk error, a hand edit) is found when read: a damaged
chunk or timing/reduction record is recomputed with a warning (the computation is
deterministic, so that is safe), a damaged `config.json` is a `DatasetError` naming
the file (without it the chunks' settings are unknown); `restart` discards the folder.

`process_lock` keeps two copies of the same process index off one dataset
(`OUT/NAME.partial.P.lock`, an OS lock the kernel drops when its holder dies), while
the processes of one `jax.distributed` job, which have different indices, share it.
`write_dataset_npz` streams the chunks into the final `.npz`, memory bounded by a chunk.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import pathlib
import shutil
import warnings
import zipfile

import numpy as np

from ..files import LockedError, atomic_path, atomic_write, exclusive_lock, temporaries


class DatasetError(ValueError):
    """A dataset file is missing, corrupted, or does not belong to the given robot."""


def partial_folder(final: pathlib.Path) -> pathlib.Path:
    """`OUT/NAME.partial` for the dataset file `OUT/NAME.npz`."""
    return final.with_suffix(".partial")


@contextlib.contextmanager
def process_lock(final: pathlib.Path, process: int):
    """Hold `OUT/NAME.partial.P.lock` (P: the JAX process index) for the block.

    Raises:
      LockedError: another process with the same index builds this dataset now.
    """
    target = final.with_suffix(f".partial.{process}")
    with contextlib.ExitStack() as stack:
        try:
            lock_file = stack.enter_context(exclusive_lock(target, "dataset"))
        except LockedError:
            raise LockedError(
                f"{final}: another dlgjk dataset run (process index {process}) is building "
                f"this dataset (it holds {target}.lock); wait for it to finish, or use "
                "another --out"
            ) from None
        yield lock_file


def prepare(partial: pathlib.Path, config: dict, *, restart: bool) -> None:
    """Process 0: start the run's folder, or keep the one a killed run left (resume).

    Args:
      partial: the `.partial` folder.
      config: (JSON-able dict) the run's settings.
      restart: discard any existing folder first.

    Raises:
      DatasetError: the folder holds a run with other settings, a damaged
        `config.json`, or files but no `config.json` (and not `restart`).
    """
    for stale in temporaries(partial.with_suffix(".npz")):  # of a run killed writing it
        stale.unlink(missing_ok=True)
    if restart and partial.exists():
        shutil.rmtree(partial)
    config_file = partial / "config.json"
    if config_file.exists():
        check_config(partial, config)
        return
    if partial.exists() and any(partial.iterdir()):
        raise DatasetError(
            f"{config_file}: missing, but {partial} holds files of an unknown run; "
            "delete the folder or pass restart=True (--restart)"
        )
    (partial / "chunks").mkdir(parents=True, exist_ok=True)
    atomic_write(config_file, json.dumps(config, indent=1))


def check_config(partial: pathlib.Path, config: dict) -> None:
    """Every process: the folder's `config.json` must hold exactly these settings.

    Raises:
      DatasetError: missing or damaged file, or other settings.
    """
    config_file = partial / "config.json"
    hint = "delete the folder or pass restart=True (--restart)"
    try:
        old = json.loads(config_file.read_text())
        if not isinstance(old, dict):
            raise ValueError("not a JSON object")
    except FileNotFoundError:
        raise DatasetError(f"{config_file}: missing (was the folder removed?); {hint}") from None
    except (ValueError, UnicodeDecodeError) as err:
        damage = f"{type(err).__name__}: {err}"
        raise DatasetError(f"{config_file}: damaged ({damage}); {hint}") from None
    changed = [k for k in sorted(set(config) | set(old)) if old.get(k) != config.get(k)]
    if changed:
        raise DatasetError(
            f"{partial}: a partial run with other settings exists (differs in "
            f"{', '.join(changed)}); {hint}"
        )


def read_record(path: pathlib.Path) -> dict | None:
    """A JSON record (`elapsed.P.json`, `reduction.json`), or None when missing or
    damaged (a warning names a damaged one; the caller recomputes it)."""
    try:
        record = json.loads(path.read_text())
        if isinstance(record, dict):
            return record
    except FileNotFoundError:
        return None
    except (ValueError, UnicodeDecodeError):
        pass
    warnings.warn(f"{path}: damaged record, ignored and recomputed", stacklevel=2)
    return None


def write_record(path: pathlib.Path, record: dict) -> None:
    """Write a JSON record atomically."""
    atomic_write(path, json.dumps(record))


def chunk_file(partial: pathlib.Path, chunk: int) -> pathlib.Path:
    """`NAME.partial/chunks/CCCCCC.npz`."""
    return partial / "chunks" / f"{chunk:06d}.npz"


def write_chunk(path: pathlib.Path, distance: np.ndarray, collision: np.ndarray) -> None:
    """Write one chunk's `distance` (n,) metres and `collision` (n,) bool atomically:
    the file appears (the chunk is done) only once its bytes are on disk."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, distance=distance, collision=collision)


def read_chunk(path: pathlib.Path, size: int, dtype) -> tuple[np.ndarray, np.ndarray]:
    """(distance (size,) `dtype` metres, collision (size,) bool) of a chunk file.

    Raises:
      DatasetError: missing, damaged (zip CRC, header) or of the wrong shape or dtype.
    """
    try:
        with np.load(path, allow_pickle=False) as f:
            distance, collision = f["distance"], f["collision"]
    except Exception as err:  # missing, zip/CRC/header damage, missing member
        raise DatasetError(f"{path}: unreadable chunk ({type(err).__name__}: {err})") from err
    want = ((size,), np.dtype(dtype)), ((size,), np.dtype(np.bool_))
    if ((distance.shape, distance.dtype), (collision.shape, collision.dtype)) != want:
        raise DatasetError(
            f"{path}: chunk holds {distance.dtype}{distance.shape} and "
            f"{collision.dtype}{collision.shape}, expected {dtype} ({size},) and bool"
        )
    return distance, collision


def chunk_done(path: pathlib.Path, size: int, dtype) -> bool:
    """True if the chunk's file exists and reads back whole; a damaged one is reported
    (warning) and counts as not done, so it is computed again and replaced."""
    if not path.exists():
        return False
    try:
        read_chunk(path, size, dtype)
    except DatasetError as err:
        warnings.warn(f"{err}; computing it again", stacklevel=2)
        return False
    return True


def write_dataset_npz(final, shape, chunks, dtype, metadata: dict) -> dict:
    """Stream the chunk files into the `.npz` `final` (atomically), as `np.savez` lays
    it out: `distance` (shape) `dtype`, `collision` (shape) bool, `metadata` (a JSON
    string: `metadata` plus `sha256` and `collision_fraction`).

    Args:
      final: the dataset file.
      shape: the grid's shape.
      chunks: (path, size) of every chunk file, in state order.
      dtype: the distance dtype.
      metadata: the metadata without checksums.

    Returns:
      The metadata written.
    """
    digests, colliding = {}, 0
    with atomic_path(final) as tmp, zipfile.ZipFile(tmp, "w", allowZip64=True) as zf:
        for name, arr_dtype in (("distance", np.dtype(dtype)), ("collision", np.dtype(bool))):
            digest = hashlib.sha256()
            header = {"descr": np.lib.format.dtype_to_descr(arr_dtype), "fortran_order": False}
            with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array_header_1_0(member, {**header, "shape": tuple(shape)})
                for path, size in chunks:
                    data = read_chunk(path, size, dtype)[name == "collision"]
                    colliding += int(data.sum()) if name == "collision" else 0
                    member.write(data.tobytes())
                    digest.update(data.tobytes())
            digests[name] = digest.hexdigest()
        total = int(np.prod(shape))
        meta = {**metadata, "collision_fraction": colliding / total, "sha256": digests}
        with zf.open("metadata.npy", "w") as member:
            np.lib.format.write_array(member, np.array(json.dumps(meta)), allow_pickle=False)
    return meta
