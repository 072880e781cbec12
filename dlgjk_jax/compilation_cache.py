"""A persistent XLA compilation cache in the user's cache folder.

The first call of a jitted kernel compiles it (seconds); with the cache on, later
processes load the compiled kernel from disk instead. `dlgjk` turns it on for every
command, and the notebooks call `enable_compilation_cache()` in their first cell.

Where: `$DLGJK_CACHE_DIR`, else `$XDG_CACHE_HOME/dlgjk_jax/xla`, else
`~/.cache/dlgjk_jax/xla` -- never the working tree. Off: `DLGJK_COMPILATION_CACHE=0`
(or `dlgjk --no-compilation-cache`).

Safety. JAX keys each entry on the program, the JAX/XLA versions, the compiler
options and the device, so a stale entry is never loaded for another program. With a
size limit set (`MAX_BYTES`), JAX takes a file lock around every read and write, so
processes sharing the folder never read a half-written entry; an entry that fails
to load is recompiled (JAX warns). A cached kernel computes the same verdicts as a
freshly compiled one: it is the same executable. Exported programs
(`persistent_kernel`) are written to a temporary file and renamed (never torn), carry
a SHA-256 checksum of their bytes (a damaged one is exported again, never loaded),
and are keyed on everything their program depends on (see `_kernel_key`).
"""

from __future__ import annotations

import hashlib
import os
import pathlib

import jax
import jaxlib
import numpy
import scipy

MAX_BYTES = 2 * 1024**3
"""Size limit of the cache folder (least recently used entries are evicted)."""
MIN_COMPILE_SECONDS = 0.0
"""Kernels that compile faster than this are not cached."""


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


def enable_compilation_cache(path: str | os.PathLike | None = None) -> pathlib.Path | None:
    """Turn on JAX's persistent compilation cache for this process.

    Args:
      path: cache folder (default `cache_dir()`).

    Returns:
      The folder in use, or None when `DLGJK_COMPILATION_CACHE=0` turned it off (or
      the folder cannot be created: the cache is an optimisation, never required).
    """
    if cache_disabled():
        return None
    folder = pathlib.Path(path).expanduser() if path is not None else cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)  # file-locked access
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


# -- Exported kernels: the trace as well as the compilation, cached ------------------
#
# The XLA cache skips compilation, but every process still traces and lowers its
# kernels in Python (about a second each for `exact_check`'s). `persistent_kernel`
# also keeps the lowered program (`jax.export`) in the cache folder, keyed on the
# package's own source, the JAX, NumPy and SciPy versions, the JAX configuration, the
# static arguments and the input shapes, so a later process loads it instead of tracing.

_SOURCE_DIGEST: str | None = None
_MEMO: dict[str, object] = {}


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


def _kernel_key(name: str, args, static: dict) -> str:
    """The cache file name of one kernel: its name and a SHA-256 of everything its
    program depends on."""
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
    text = repr((name, _source_digest(), config, avals, ids))
    return f"{name}-{hashlib.sha256(text.encode()).hexdigest()}"


def persistent_kernel(jitted, name: str, *args, **static):
    """Call `jitted(*args, **static)` through an exported program cached on disk.

    Args:
      jitted: a `jax.jit` function whose keyword arguments `static` are static.
      name: the kernel's name (the cache file's prefix).
      *args: arrays (positional, not static).
      **static: static arguments, identified by their `fingerprint` (a `Robot`) or
        their `repr`.

    Returns:
      What `jitted(*args, **static)` returns. Without a cache folder (cache off),
      with several devices (sharded inputs), or when the cached program cannot be
      read, `jitted` is simply called.
    """
    folder = jax.config.jax_compilation_cache_dir
    if not folder or cache_disabled() or jax.local_device_count() != 1:
        return jitted(*args, **static)
    key = _kernel_key(name, args, static)
    call = _MEMO.get(key)
    if call is None:
        call = _load_or_export(pathlib.Path(folder) / "exported" / key, jitted, args, static)
        _MEMO[key] = call
    return call(*args)


def _load_or_export(path: pathlib.Path, jitted, args, static):
    from jax import export

    try:
        blob = path.read_bytes()
        payload = blob[64:]
        if blob[:64].decode() != hashlib.sha256(payload).hexdigest():
            raise ValueError("checksum")  # a damaged file is never loaded
        exported = export.deserialize(bytearray(payload))
    except Exception:  # absent, damaged or from another JAX: export it again
        try:
            exported = export.export(jitted)(*args, **static)
            payload = bytes(exported.serialize())
        except Exception:  # not exportable here: trace it as usual (an error re-raises)
            return lambda *a: jitted(*a, **static)
        try:
            from .files import atomic_write  # readers see the old file or the whole new one

            atomic_write(path, hashlib.sha256(payload).hexdigest().encode() + payload)
        except OSError:
            pass
    return jax.jit(exported.call)
