"""Safe file writes: atomic replacement and one-writer locks.

Every file the package writes (models, datasets, figures, reports, partial-run
records) goes through `atomic_write` or `atomic_path`: the bytes go to a temporary
file in the same folder, are flushed to disk (`fsync`), and the temporary file is
renamed over the target (`os.replace`, atomic on POSIX and Windows). A process killed
at any point leaves either the old file or the complete new one, never a torn file.

`write_keyed` and `read_keyed` hold the cache files' one format (compiled kernels,
mesh pieces): the SHA-256 hex digest (64 ASCII bytes) of everything after it, a magic
line, the key text's length in bytes as a decimal line, the key text (UTF-8), and the
payload; written atomically, readable by this user only, and read back only from a file
this user alone could have written (`untrusted`), whole and keyed exactly as asked.

`exclusive_lock` guards outputs that one process at a time may write (a model path,
a dataset folder). It uses an OS file lock (`filelock`, `fcntl.flock` on POSIX),
which the kernel releases when the holder dies, so a killed run never leaves a
stale lock behind.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pathlib
import stat
import tempfile
from collections.abc import Iterator


class LockedError(OSError):
    """Another process holds the lock of an output file or folder."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_folder(folder: pathlib.Path) -> None:
    """Make a rename in `folder` durable (POSIX; a no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def temporaries(path) -> list[pathlib.Path]:
    """Temporary files `atomic_path` made for `path` that a killed writer left beside
    it (remove them only while holding `path`'s lock: a live writer may own one)."""
    path = pathlib.Path(path)
    return sorted(path.parent.glob(f".{path.name}.*.tmp"))


@contextlib.contextmanager
def atomic_path(path, *, suffix: str | None = None) -> Iterator[pathlib.Path]:
    """Yield a temporary path beside `path`; on success rename it over `path`.

    For writers that want a file name (`np.savez`, `savefig`). The temporary file
    keeps `path`'s suffix (or `suffix`), so writers that pick a format from the
    name still do. On an exception the temporary file is removed and `path` is
    untouched.

    Args:
      path: the final file.
      suffix: the temporary file's suffix (default: `path`'s).
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(
        prefix=f".{path.name}.",
        suffix=(path.suffix if suffix is None else suffix) + ".tmp",
        dir=path.parent,
    )
    os.close(fd)
    tmp = pathlib.Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
            os.fchmod(f.fileno(), 0o666 & ~_umask())  # mkstemp's 0o600: as open() would
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)


def atomic_write(path, data: bytes | str) -> pathlib.Path:
    """Write `data` to `path` atomically (old file or complete new one, never torn).

    Args:
      path: the file; its folder is created.
      data: bytes, or text (written as UTF-8).

    Returns:
      `path` as a `pathlib.Path`.
    """
    path = pathlib.Path(path)
    payload = data.encode() if isinstance(data, str) else bytes(data)
    with atomic_path(path) as tmp:
        tmp.write_bytes(payload)
    return path


@contextlib.contextmanager
def exclusive_lock(target, what: str) -> Iterator[pathlib.Path]:
    """Hold `TARGET.lock` for the block, or refuse at once if another process holds it.

    Holding it, no other writer of `target` runs, so temporary files a killed writer
    left beside `target` (`atomic_path`) are removed. The lock file itself stays (an
    empty file; removing it would race with the next writer).

    Args:
      target: the output the lock guards (a file or a folder); the lock file is
        `target` with `.lock` appended, beside it.
      what: how the error names the output ("model file", "dataset").

    Raises:
      LockedError: another process holds the lock; the message names the output
        and the lock file.
    """
    from filelock import FileLock, Timeout

    target = pathlib.Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    lock_file = target.with_name(target.name + ".lock")
    lock = FileLock(lock_file)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise LockedError(
            f"{target}: another process is writing this {what} (it holds {lock_file}); "
            f"wait for it to finish, or write to another path"
        ) from None
    try:
        for stale in temporaries(target):  # of a killed writer
            stale.unlink(missing_ok=True)
        yield lock_file
    finally:
        lock.release()


def unknown_key_hint(key, valid) -> str:
    """'; did you mean 'KEY'?' for the valid key nearest `key`, or '' when none is near:
    the tail of every reader's one-line error for a key it does not know (robot,
    model and scene files refuse unknown keys rather than ignore them)."""
    import difflib

    near = difflib.get_close_matches(str(key), list(valid), n=1, cutoff=0.5)
    return f"; did you mean {near[0]!r}?" if near else ""


def untrusted(path: pathlib.Path, st: os.stat_result | None = None) -> str | None:
    """Why `path` must not be trusted (writable by group or others, or owned by another
    user), or None. POSIX only: elsewhere there are no such mode bits to check."""
    if not hasattr(os, "getuid"):
        return None
    st = st if st is not None else os.stat(path)
    if st.st_uid != os.getuid():
        return f"is owned by uid {st.st_uid}, not by you (uid {os.getuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"is writable by group or others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def write_keyed(path, magic: bytes, key: str, payload: bytes) -> None:
    """Write a cache file (module docstring) atomically, readable by this user only
    (OSError: the write failed)."""
    body = magic + b"%d\n" % len(key.encode()) + key.encode() + payload
    atomic_write(path, hashlib.sha256(body).hexdigest().encode() + body)
    os.chmod(path, 0o600)  # only this user's (atomic_write follows the umask)


def read_keyed(path, magic: bytes, key: str, what: str) -> bytes:
    """The payload of a cache file (module docstring) whose key is exactly `key`.

    Raises:
      FileNotFoundError: there is no file.
      ValueError: the file is another user's or writable by others, torn or changed
        (checksum), not a `what` file of this format, or keyed otherwise.
    """
    with open(path, "rb") as f:
        why = untrusted(pathlib.Path(path), os.fstat(f.fileno()))
        blob = f.read()
    if why:
        raise ValueError(f"the file {why}")
    digest, body = blob[:64], blob[64:]
    if digest != hashlib.sha256(body).hexdigest().encode():
        raise ValueError("checksum mismatch")
    if not body.startswith(magic):
        raise ValueError(f"not a {what} file of this format")
    length, _, rest = body[len(magic) :].partition(b"\n")
    if not length.isdigit() or rest[: int(length)] != key.encode():
        raise ValueError(f"its key is another {what}'s: another input, option or version")
    return rest[int(length) :]
