"""A persistent XLA compilation cache in the user's cache folder.

The first call of a jitted kernel compiles it (seconds); with the cache on, later
processes load the compiled kernel from disk instead. `dlgjk` turns it on for every
command, and the notebooks call `enable_compilation_cache()` in their first cell.

Where: `$DLGJK_CACHE_DIR`, else `$XDG_CACHE_HOME/dlgjk_jax/xla`, else
`~/.cache/dlgjk_jax/xla` -- never the working tree. Off: `DLGJK_COMPILATION_CACHE=0`
(or `dlgjk --no-compilation-cache`). Every program is cached, however fast it compiled,
so a warm process compiles nothing; `DLGJK_CACHE_MIN_COMPILE_SECONDS` caches only those
that took at least that long (JAX's size-limited cache reads every entry's timestamp on
each write, so a full folder makes each write slower: where many programs are compiled
once, as in a test run, writing the fast ones costs more than compiling them again).

Safety. A cached kernel gives verdicts, so the folder must be one only this user can
write: a folder (or its `exported` subfolder) writable by group or others, or owned
by another user, is refused (POSIX), and so is one that takes no write (read-only,
full disk; probed once per process). Either way one `CacheWarning` names the folder
and the fix, and the process runs uncached: JAX's own cache is not turned on there,
so it does not warn once per kernel. A write that fails later (the disk fills) is
the same one warning, and turns the cache off for the rest of the process. JAX keys
each XLA entry on the program, the JAX/XLA versions, the compiler options and the
device, and with a size limit set (`MAX_BYTES`) takes a file lock around every read
and write. Exported programs (`persistent_kernel`) are written to a temporary file
and renamed (never torn), readable by this user only, and carry the full text of
their key (`_key_text`: the kernel, the package's source digest, the versions and
configuration, the input shapes and dtypes, the static arguments, a robot by its
fingerprint) under a SHA-256 checksum of key and program. A file whose key is not
exactly the caller's (another robot's kernel copied under this robot's name), whose
checksum or whose program's input shapes do not match, or that another user could
have written, is never run: one warning names it, and it is exported again over it.
The key catches copies and mix-ups; against a hostile writer, who could forge a key,
the folder's own permissions are the guard.
"""

from __future__ import annotations

import hashlib
import math
import os
import pathlib
import tempfile
import warnings
from collections.abc import Callable

import jax
import jaxlib
import numpy
import scipy

from .files import read_keyed, untrusted, write_keyed

MAX_BYTES = 2 * 1024**3
"""Size limit of the cache folder (least recently used entries are evicted)."""
MIN_COMPILE_SECONDS = 0.0
"""Kernels that compile faster than this are not cached (default of
`$DLGJK_CACHE_MIN_COMPILE_SECONDS`, `min_compile_seconds`)."""
PROBE_BYTES = 64 * 1024
"""Bytes written (and removed) once per folder to learn that it takes writes."""


class CacheWarning(UserWarning):
    """The cache folder is refused or failing, or a cached kernel is not the caller's."""


def cache_dir() -> pathlib.Path:
    """Folder of the cache: `$DLGJK_CACHE_DIR`, else `$XDG_CACHE_HOME/dlgjk_jax/xla`,
    else `~/.cache/dlgjk_jax/xla`."""
    if os.environ.get("DLGJK_CACHE_DIR"):
        return pathlib.Path(os.environ["DLGJK_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache"
    return pathlib.Path(base).expanduser() / "dlgjk_jax" / "xla"


def cache_disabled() -> bool:
    """True when `DLGJK_COMPILATION_CACHE` is `0`, `off`, `false` or `no`."""
    return os.environ.get("DLGJK_COMPILATION_CACHE", "1").strip().lower() in {
        "0",
        "off",
        "false",
        "no",
    }


def min_compile_seconds() -> float:
    """Seconds: `$DLGJK_CACHE_MIN_COMPILE_SECONDS` if set, else `MIN_COMPILE_SECONDS`;
    programs that compiled faster are not written to the cache.

    Raises:
      ValueError: the variable is not a finite number >= 0.
    """
    text = os.environ.get("DLGJK_CACHE_MIN_COMPILE_SECONDS", "").strip()
    if not text:
        return MIN_COMPILE_SECONDS
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(
            f"DLGJK_CACHE_MIN_COMPILE_SECONDS must be a number of seconds >= 0, got {text!r}"
        )
    return value


def enable_compilation_cache(path: str | os.PathLike | None = None) -> pathlib.Path | None:
    """Turn on JAX's persistent compilation cache for this process.

    Args:
      path: cache folder (default `cache_dir()`).

    Returns:
      The folder in use, or None when `DLGJK_COMPILATION_CACHE=0` turned it off, or
      the folder is refused (writable by others, another user's) or cannot be
      written: then one `CacheWarning` says why and how to fix it, and the process
      runs uncached (the cache is an optimisation, never required).

    Raises:
      ValueError: `$DLGJK_CACHE_MIN_COMPILE_SECONDS` is set to something other than a
        number >= 0.
    """
    if cache_disabled():
        return None
    minimum = min_compile_seconds()
    folder = pathlib.Path(path).expanduser() if path is not None else cache_dir()
    if not _usable(folder):
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)  # file-locked access
    jax.config.update("jax_persistent_cache_min_compile_time_secs", minimum)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


# -- Folder trust: checked once per folder and process ------------------------------

_FOLDERS: dict[str, bool] = {}
"""Cache folder -> usable (trusted and writable), as first found in this process."""

_FIX_TRUST = (
    "chmod go-w {folder} if it is yours, or set DLGJK_CACHE_DIR to a folder only you can write"
)


def _fix_write(folder: pathlib.Path) -> str:
    return (
        f"free disk space or make it writable (chmod u+w {folder}), set DLGJK_CACHE_DIR "
        f"to another folder, or DLGJK_COMPILATION_CACHE=0"
    )


def _usable(folder: pathlib.Path) -> bool:
    """Whether `folder` may hold the cache: it and its `exported` subfolder exist, are
    this user's and writable by no one else, and take a write. The first refusal of a
    folder gives one `CacheWarning`; the answer is kept for the process."""
    known = _FOLDERS.get(str(folder))
    if known is not None:
        return known
    exported = folder / "exported"
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)  # only yours, if new
        exported.mkdir(mode=0o700, exist_ok=True)
        distrust = [(sub, untrusted(sub)) for sub in (folder, exported)]
    except OSError as err:
        return _refuse(folder, f"cannot be created ({err.strerror})", _fix_write(folder))
    for sub, why in distrust:
        if why:
            return _refuse(folder, f"is refused: {sub} {why}", _FIX_TRUST.format(folder=sub))
    try:
        for sub in (folder, exported):
            _probe_write(sub)
    except OSError as err:
        return _refuse(folder, f"is not writable ({err.strerror})", _fix_write(folder))
    _FOLDERS[str(folder)] = True
    return True


def _probe_write(folder: pathlib.Path) -> None:
    """Write `PROBE_BYTES` to a temporary file in `folder` and remove it (OSError: it
    takes no writes -- read-only, or a full disk)."""
    with tempfile.TemporaryFile(dir=folder, prefix=".dlgjk-probe-") as f:
        f.write(b"\0" * PROBE_BYTES)
        f.flush()
        os.fsync(f.fileno())


def _refuse(folder: pathlib.Path, why: str, fix: str) -> bool:
    """Mark `folder` unusable for this process and say so, once (returns False)."""
    first = _FOLDERS.get(str(folder)) is not False
    _FOLDERS[str(folder)] = False
    if first:
        warnings.warn(
            f"dlgjk_jax: compilation cache {folder} {why}; running uncached. Fix: {fix}.",
            CacheWarning,
            stacklevel=4,
        )
    return False


def _stop_xla_cache(folder: pathlib.Path) -> None:
    """Turn JAX's own cache off for the rest of the process if it is set to `folder`
    (set by hand, or before `folder` failed): it would load entries from a refused
    folder, or warn once per kernel on a failing one."""
    if (
        jax.config.jax_compilation_cache_dir == str(folder)
        and jax.config.jax_enable_compilation_cache
    ):
        from jax.experimental.compilation_cache import compilation_cache as xla_cache

        jax.config.update("jax_enable_compilation_cache", False)
        xla_cache.reset_cache()  # JAX reads the flag once; this makes it read it again


# -- Exported kernels: the trace as well as the compilation, cached ------------------
#
# The XLA cache skips compilation, but every process still traces and lowers its
# kernels in Python (about a second each for `exact_check`'s). `persistent_kernel`
# also keeps the lowered program (`jax.export`) in the cache folder, keyed on the
# package's own source, the JAX, NumPy and SciPy versions, the JAX configuration, the
# static arguments and the input shapes, so a later process loads it instead of tracing.
#
# File format: `files.write_keyed`'s, with `_MAGIC` and the serialized `Exported` as
# its payload.

_MAGIC = b"dlgjk_jax exported kernel 2\n"
_SOURCE_DIGEST: str | None = None
_MEMO: dict[str, Callable] = {}


def _source_digest() -> str:
    """SHA-256 of every .py file of the package (a changed kernel never loads a stale
    exported one)."""
    global _SOURCE_DIGEST
    if _SOURCE_DIGEST is None:
        digest = hashlib.sha256()
        root = pathlib.Path(__file__).parent
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
        _SOURCE_DIGEST = digest.hexdigest()
    return _SOURCE_DIGEST


def _key_text(name: str, args, static: dict) -> str:
    """Everything one kernel's program depends on, as text: its name, the package's
    source digest, the versions and configuration, the input shapes and dtypes, and
    the static arguments (a `Robot` by its fingerprint, others by `repr`)."""
    avals = [(tuple(a.shape), str(a.dtype)) for a in args]
    config = [
        jax.__version__,
        jaxlib.__version__,
        numpy.__version__,  # the robot's tables (hulls, padding) are baked into the program
        scipy.__version__,
        jax.config.jax_enable_x64,
        jax.config.jax_numpy_rank_promotion,
        jax.config.jax_default_matmul_precision,
        jax.default_backend(),
        os.environ.get("XLA_FLAGS", ""),
    ]
    ids = sorted((k, getattr(v, "fingerprint", None) or repr(v)) for k, v in static.items())
    return repr((name, _source_digest(), config, avals, ids))


def persistent_kernel(jitted, name: str, *args, custom_calls: tuple[str, ...] = (), **static):
    """Call `jitted(*args, **static)` through an exported program cached on disk.

    Args:
      jitted: a `jax.jit` function whose keyword arguments `static` are static.
      name: the kernel's name (the cache file's prefix).
      *args: arrays (positional, not static).
      custom_calls: the custom-call targets the program calls (the native kernel's):
        `jax.export` refuses any other, and a loaded program calls them by name, so
        they must be registered in the process that runs it (as the caller's own
        `jitted` needs them too).
      **static: static arguments, identified by their `fingerprint` (a `Robot`) or
        their `repr`.

    Returns:
      What `jitted(*args, **static)` returns. Without a cache folder (cache off),
      with a refused or unwritable folder (`_usable`), with several devices (sharded
      inputs), or when the program cannot be exported, `jitted` is simply called.
    """
    folder = jax.config.jax_compilation_cache_dir
    if not folder or cache_disabled() or jax.local_device_count() != 1:
        return jitted(*args, **static)
    if not _usable(pathlib.Path(folder)):
        _stop_xla_cache(pathlib.Path(folder))
        return jitted(*args, **static)
    text = _key_text(name, args, static)
    key = f"{name}-{hashlib.sha256(text.encode()).hexdigest()}"  # the file's name
    call = _MEMO.get(key)
    if call is None:
        call = _load_or_export(pathlib.Path(folder), key, text, jitted, args, static, custom_calls)
        _MEMO[key] = call
    return call(*args)


def _load_or_export(
    folder: pathlib.Path, key: str, text: str, jitted, args, static, custom_calls=()
):
    """The exported program of `key` from `folder`, if it is exactly the caller's;
    else exported now and written over it (a file that is there but not the caller's
    gives one `CacheWarning`)."""
    from jax import export

    path = folder / "exported" / key
    exported = None
    try:
        exported = _load(path, text, args)
    except FileNotFoundError:
        pass
    except Exception as err:  # damaged, another kernel's, another JAX's: never run
        warnings.warn(
            f"dlgjk_jax: cached kernel {path} is not used ({err}); exporting it again over it.",
            CacheWarning,
            stacklevel=4,
        )
    if exported is not None:
        return jax.jit(exported.call)
    try:
        allowed = [export.DisabledSafetyCheck.custom_call(t) for t in custom_calls]
        exported = export.export(jitted, disabled_checks=allowed)(*args, **static)
        payload = bytes(exported.serialize())
    except Exception:  # not exportable here: trace it as usual (an error re-raises)
        return lambda *a: jitted(*a, **static)
    try:  # readers see the old file or the whole new one
        write_keyed(path, _MAGIC, text, payload)
    except OSError as err:  # a full disk: said once, then uncached
        _refuse(folder, f"failed a write ({err.strerror})", _fix_write(folder))
        _stop_xla_cache(folder)
    return jax.jit(exported.call)


def _load(path: pathlib.Path, text: str, args):
    """The `Exported` in `path`, checked to be the caller's: the file is this user's
    and only theirs, its checksum covers key and program, its key text is exactly
    `text`, and its inputs are `args`' shapes and dtypes.

    Raises:
      FileNotFoundError: there is no file.
      ValueError: the file is not the caller's (the message says how).
    """
    from jax import export

    payload = read_keyed(path, _MAGIC, text, "exported-kernel")
    exported = export.deserialize(bytearray(payload))
    avals = [(tuple(a.shape), str(a.dtype)) for a in exported.in_avals]
    if avals != [(tuple(a.shape), str(a.dtype)) for a in args]:
        raise ValueError(f"its inputs {avals} are not the call's")
    return exported
