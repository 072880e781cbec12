"""Which GJK kernel the checkers run: the native C++ lowering where it is built and JAX
computes on the CPU, else the pure-JAX kernel; and `backend_info`, which says so."""

from __future__ import annotations

import functools
import os

import jax

from ..geometry.native_library import native_disabled, native_unavailable_reason


def kernel_backend() -> str:
    """The GJK kernel `exact_check` runs: `"native"` (the C++ lowering of
    `geometry.posed_gjk`) where it is built and JAX computes on the CPU, else `"jax"`
    (the pure-JAX kernel: GPUs, TPUs, and builds without a C++ compiler), or when
    `DLGJK_NATIVE=0` asks for it (read at each call). On a CPU without the native
    kernel, one warning per process says why and how to get it."""
    if jax.default_backend() != "cpu":
        return "jax"
    reason = native_unavailable_reason()
    if reason is None:
        return "native"
    if not native_disabled():  # asked for: nothing to say
        _say_no_native(reason)
    return "jax"


@functools.cache
def _say_no_native(reason: str) -> None:
    """The one warning of a process (per reason) that the native kernel is missing."""
    import warnings

    warnings.warn(f"dlgjk_jax: {reason}", RuntimeWarning, stacklevel=4)


def backend_info() -> dict:
    """Which kernel checks run on, and why: `{"kernel": "native" | "jax", "jax_backend":
    jax.default_backend(), "threads": the native kernel's worker threads or None,
    "reason": None, or one line on why the native kernel is not in use}`."""
    kernel = kernel_backend()
    reason = native_unavailable_reason()
    if reason is None and kernel != "native":
        reason = f"JAX computes on {jax.default_backend()}: the pure-JAX kernel runs there"
    threads = os.environ.get("DLGJK_THREADS", "").strip()
    return {
        "kernel": kernel,
        "jax_backend": jax.default_backend(),
        "threads": (int(threads) if threads.isdigit() and int(threads) > 0 else os.cpu_count())
        if kernel == "native"
        else None,
        "reason": reason,
    }
