"""The native CPU kernels' library: the extension `dlgjk_jax._src.geometry._gjk_native`
(C++17, `geometry/native/`, built by setup.py when a compiler is there), its XLA FFI
targets, their registration with XLA (once per process, on first use), and whether the
native kernels are in use.

Each kernel is the CPU lowering of a JAX function, its contract, defined beside it:
`posed.posed_gjk`, `posed_signed.posed_signed_distance`, `pair_bounds.pair_bounds`,
`grouped.grouped_check`, `robots.kinematics.link_poses` and `learning.dlnet.logit_free`.
`DLGJK_NATIVE=0` (read at each call) asks for the pure-JAX kernels everywhere.
"""

from __future__ import annotations

import ctypes
import os
import threading

import jax
import numpy as np

KERNEL_VERSION = 9
"""The FFI signatures this package calls and the rules of their results; the
extension's own KERNEL_VERSION must match."""
POSED_GJK_TARGETS = {
    np.dtype(np.float32): ("dlgjk_posed_gjk_f32", "DlgjkPosedGjkF32"),
    np.dtype(np.float64): ("dlgjk_posed_gjk_f64", "DlgjkPosedGjkF64"),
}
"""The handlers of `posed.py`: (target name, handler symbol) per dtype."""
POSED_SIGNED_TARGETS = {
    np.dtype(np.float32): ("dlgjk_posed_signed_f32", "DlgjkPosedSignedF32"),
    np.dtype(np.float64): ("dlgjk_posed_signed_f64", "DlgjkPosedSignedF64"),
}
"""The handlers of `posed_signed.py`."""
PAIR_BOUNDS_TARGETS = {
    np.dtype(np.float32): ("dlgjk_pair_bounds_f32", "DlgjkPairBoundsF32"),
    np.dtype(np.float64): ("dlgjk_pair_bounds_f64", "DlgjkPairBoundsF64"),
}
"""The handlers of `pair_bounds.py`."""
GROUPED_CHECK_TARGETS = {
    np.dtype(np.float32): ("dlgjk_grouped_check_f32", "DlgjkGroupedCheckF32"),
    np.dtype(np.float64): ("dlgjk_grouped_check_f64", "DlgjkGroupedCheckF64"),
}
"""The handlers of `grouped.py`."""
LINK_POSES_TARGETS = {
    np.dtype(np.float32): ("dlgjk_link_poses_f32", "DlgjkLinkPosesF32"),
    np.dtype(np.float64): ("dlgjk_link_poses_f64", "DlgjkLinkPosesF64"),
}
"""The handlers of `robots.kinematics.link_poses`."""
DLNET_LOGITS_TARGETS = {np.dtype(np.float32): ("dlgjk_dlnet_logits_f32", "DlgjkDlnetLogitsF32")}
"""The handler of `learning.dlnet.logit_free` (float32 only, as DLNet is)."""
_ALL_TARGETS = (
    POSED_GJK_TARGETS,
    POSED_SIGNED_TARGETS,
    PAIR_BOUNDS_TARGETS,
    GROUPED_CHECK_TARGETS,
    LINK_POSES_TARGETS,
    DLNET_LOGITS_TARGETS,
)
BACKENDS = (None, "native", "jax")
NATIVE_TARGETS = tuple(t for targets in _ALL_TARGETS for t, _ in targets.values())
"""The custom-call targets of the native kernels (what `jax.export` must be told of)."""


_lock = threading.Lock()
_status: list[str | None] = []  # [None]: registered; [reason]: unavailable; []: not yet tried
_library: list[ctypes.CDLL] = []  # the loaded extension, once registered


def _load_native() -> str | None:
    """Register the native handlers with XLA once; None on success, else why not."""
    with _lock:
        if not _status:
            _status.append(_register())
        return _status[0]


def _register() -> str | None:
    try:
        from . import _gjk_native
    except ImportError:
        return (
            "native GJK kernel not built (no C++ compiler at install time); using the "
            "pure-JAX kernel; reinstall with g++ to get it"
        )
    if getattr(_gjk_native, "KERNEL_VERSION", None) != KERNEL_VERSION:
        return (
            "native GJK kernel is stale (built from older sources); using the pure-JAX "
            "kernel; reinstall (pip install -e .) to rebuild it"
        )
    lib = ctypes.CDLL(_gjk_native.__file__)
    for target, symbol in (pair for targets in _ALL_TARGETS for pair in targets.values()):
        capsule = jax.ffi.pycapsule(getattr(lib, symbol))
        jax.ffi.register_ffi_target(target, capsule, platform="cpu")
    _library.append(lib)
    return None


DISABLED = "native GJK kernel disabled (DLGJK_NATIVE=0); using the pure-JAX kernel"


def native_disabled() -> bool:
    """True while `DLGJK_NATIVE=0` asks for the pure-JAX kernel (read at each call)."""
    return os.environ.get("DLGJK_NATIVE", "1").strip() == "0"


def native_available() -> bool:
    """True where the native CPU kernel is built, registered and not disabled."""
    return native_unavailable_reason() is None


def native_unavailable_reason() -> str | None:
    """One line on why the native kernel is not used (`DISABLED`, or why it could not
    be registered), or None where it is available."""
    return DISABLED if native_disabled() else _load_native()


def native_library() -> ctypes.CDLL | None:
    """The loaded extension (its direct entries, `checking.state_check`), or None where
    the native kernel is not available."""
    return _library[0] if native_available() else None


def check_backend(backend: str | None) -> None:
    """Refuses a `backend=` argument of the native kernels' JAX functions: not one of
    `BACKENDS`, or "native" where the native kernel is not available (ValueError)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "native" and not native_available():
        raise ValueError(f"backend='native': {native_unavailable_reason()}")


def dispatch(backend: str | None, native, reference, *operands):
    """The one rule of `backend=`: "jax" runs `reference(*operands)`, "native" runs
    `native(*operands)` (the custom call), None the native one on CPU where it is
    available (`jax.lax.platform_dependent`, so one traced program still runs on any
    platform) and the reference elsewhere. `check_backend` first."""
    if backend == "jax" or (backend is None and not native_available()):
        return reference(*operands)
    if backend == "native":
        return native(*operands)
    return jax.lax.platform_dependent(*operands, cpu=native, default=reference)
