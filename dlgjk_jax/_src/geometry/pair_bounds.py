"""Broadphase bounds of collider pairs from the colliders' poses, with a native CPU
lowering.

Each collider is enclosed in a sphere about its vertex mean m (a point of the hull)
and in a capsule (`capsule.py`). For a collider pair (a, b) at one state,
`upper = |m_a - m_b|` bounds its distance above and
`lower = max(upper - R_a - R_b, capsule.lower_bound(...))` below, the capsule bound's
rounding allowance set by `scale = max |m| + max R` over all the state's colliders.

Backends, one contract (the same arguments, shapes, dtypes and results):
  * "jax": the reference, the maths above in JAX (`checking.colliders.pair_bounds`
    calls it).
  * "native": the XLA FFI custom call `dlgjk_pair_bounds_f32` / `_f64` (C++17,
    `geometry/native/pair_bounds.cc`, in the extension of `posed.py`), CPU only, the
    same maths as written, without fused multiply-adds: results agree with "jax" to
    rounding (the capsule margin covers either rounding), not bit for bit.
  * None: "native" on CPU where the extension loaded, else "jax".

Batching: `jax.vmap` adds leading axes, taken in one call (vmap_method="expand_dims":
the static collider tables are not copied per state). The bounds are not
differentiable on the native backend (no broadphase needs it).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from . import capsule
from .native_library import PAIR_BOUNDS_TARGETS, check_backend, dispatch
from .support import pose_points


def pair_bounds(center, radius, segment, capsule_radius, rot, trans, col_a, col_b, *,
                backend: str | None = None):  # fmt: skip
    """(lower, upper), each (K,): bounds on the distances of K collider pairs of one
    state, metres (see the module docstring).

    Args:
      center: (C, 3) each collider's bounding-sphere centre (vertex mean), link frame.
      radius: (C,) bounding-sphere radii, metres.
      segment: (C, 2, 3) bounding-capsule segment ends, link frame, metres.
      capsule_radius: (C,) bounding-capsule radii, metres.
      rot, trans: (C, 3, 3) and (C, 3) the colliders' poses (world = rot @ p + trans);
        their dtype (float32 or float64) is that of the results and the tables.
      col_a, col_b: (K,) integer collider indices in [0, C). Checked when concrete; a
        traced one out of range gives lower = upper = NaN.
      backend: None (native on CPU where built, else JAX), "native" or "jax".

    Raises:
      ValueError: malformed shapes or dtypes, a concrete index out of range, a bad
        `backend`, or backend="native" where the kernel is not available.
    """
    ops = checked_operands(center, radius, segment, capsule_radius, rot, trans, col_a, col_b)
    check_backend(backend)
    return dispatch(backend, _native_bounds, _jax_bounds, *ops)


def checked_operands(center, radius, segment, capsule_radius, rot, trans, col_a, col_b):
    """`pair_bounds`' arguments as JAX arrays in trans's dtype (indices int32), their
    shapes, dtypes and concrete collider indices checked (ValueError naming the
    argument); `grouped.grouped_check` checks its bound tables with it too."""
    trans = jnp.asarray(trans)
    if trans.dtype not in PAIR_BOUNDS_TARGETS:
        raise ValueError(f"trans must be float32 or float64, got {trans.dtype}")
    if trans.ndim != 2 or trans.shape[1] != 3 or trans.shape[0] < 1:
        raise ValueError(f"trans must be a (C, 3) array with C >= 1, got {trans.shape}")
    n_col, dtype = trans.shape[0], trans.dtype
    col_a = jnp.asarray(col_a)
    if col_a.ndim != 1:
        raise ValueError(f"col_a must be a (K,) array of collider indices, got {col_a.shape}")
    k = col_a.shape[0]
    out = []
    for name, x, shape in (
        ("center", center, (n_col, 3)),
        ("radius", radius, (n_col,)),
        ("segment", segment, (n_col, 2, 3)),
        ("capsule_radius", capsule_radius, (n_col,)),
        ("rot", rot, (n_col, 3, 3)),
        ("trans", trans, (n_col, 3)),
        ("col_a", col_a, (k,)),
        ("col_b", col_b, (k,)),
    ):
        x = jnp.asarray(x)
        if x.shape != shape:
            raise ValueError(
                f"{name} must have shape {shape} (C = {n_col} colliders, K = {k} pairs), "
                f"got {x.shape}"
            )
        if name.startswith("col"):
            x = checked_indices(name, x, n_col, "collider")
        else:
            if not (jnp.issubdtype(x.dtype, jnp.floating) or jnp.issubdtype(x.dtype, jnp.integer)):
                raise ValueError(f"{name} must be a real array, got {x.dtype}")
            x = x.astype(dtype)
        out.append(x)
    return tuple(out)


def checked_indices(name: str, x, size: int, what: str):
    """(K,) int32 indices in [0, size): integer dtype required, and concrete values
    checked (a traced index out of range is the kernels' to catch); ValueError naming
    `name` and the first bad `what` index."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.integer):
        raise ValueError(f"{name} must hold integer {what} indices, got {x.dtype}")
    if not isinstance(x, jax.core.Tracer):
        values = np.asarray(x)
        bad = (values < 0) | (values >= size)
        if np.any(bad):
            raise ValueError(f"{name} holds {what} index {values[bad][0]} outside [0, {size})")
    return x.astype(jnp.int32)


def _jax_bounds(center, radius, segment, capsule_radius, rot, trans, col_a, col_b):
    """The pure-JAX reference (the maths of `checking.colliders.pair_bounds`)."""
    centers = pose_points(center[:, None], rot, trans)[:, 0]
    upper = jnp.linalg.norm(centers[col_a] - centers[col_b], axis=-1)
    sphere = upper - radius[col_a] - radius[col_b]
    posed = pose_points(segment, rot, trans)
    scale = jnp.max(jnp.abs(centers)) + jnp.max(radius)
    bound = jax.vmap(capsule.lower_bound, in_axes=(0, 0, 0, 0, None))(
        posed[col_a], capsule_radius[col_a], posed[col_b], capsule_radius[col_b], scale
    )
    n_col = trans.shape[0]
    valid = (col_a >= 0) & (col_a < n_col) & (col_b >= 0) & (col_b < n_col)
    nan = jnp.asarray(jnp.nan, trans.dtype)
    return jnp.where(valid, jnp.maximum(sphere, bound), nan), jnp.where(valid, upper, nan)


def _native_bounds(center, radius, segment, capsule_radius, rot, trans, col_a, col_b):
    """The XLA FFI custom call (CPU)."""
    out = jax.ShapeDtypeStruct(col_a.shape, trans.dtype)
    call = jax.ffi.ffi_call(
        PAIR_BOUNDS_TARGETS[np.dtype(trans.dtype)][0], (out, out), vmap_method="expand_dims"
    )
    lower, upper = call(
        rot, trans, center, radius, segment, capsule_radius, col_a, col_b,
        margin_eps=np.float64(capsule.MARGIN_EPS),
    )  # fmt: skip
    return lower, upper
