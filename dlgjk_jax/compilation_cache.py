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
freshly compiled one: it is the same executable.
"""

from __future__ import annotations

import os
import pathlib

import jax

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
