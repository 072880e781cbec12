"""Signed distances between posed colliders, M queries at once, with a native CPU lowering.

Query m is `signed_distance(pose_points(table[col_a[m]], rot_a[pose_a[m]],
trans_a[pose_a[m]]), pose_points(table[col_b[m]], rot_b[pose_b[m]], trans_b[pose_b[m]]))`
of `signed_distance.py`: GJK's distance where its certified lower bound is > 0 (that
bound where GJK did not converge), else minus EPA's penetration depth (`epa.py`) where
GJK found the origin inside, else 0.
The operands, their checks, the pose tables and the rules for skipped queries (`need`
False: +inf, converged) and invalid indices (NaN, lower bound 0, not converged) are
`posed.posed_gjk`'s.

Backends, one contract, as `posed.py`:
  * "jax": the reference, `signed_distance.signed_query` on the posed hulls
    (`support.Posed`), vmapped; every platform.
  * "native": the XLA FFI custom call `dlgjk_posed_signed_f32` / `_f64` (C++17,
    `geometry/native/gjk_posed.cc` and `epa_math.h`), CPU only, threaded as
    `posed_gjk`'s. It runs EPA only for the queries GJK does not certify apart; the
    pure-JAX kernel runs it for every query (and so compiles it), which is why the
    native one is the faster to compile as well as to run.
  * None: "native" on CPU where the extension loaded, else "jax".

Gradients stay in JAX: the kernels return the face that gives each value (GJK's final
simplex, or EPA's nearest face with a 4th weight 0), and the derivative is that of the
value recomputed from the (differentiable) inputs with the face fixed
(`posed.differentiable`), so `jax.grad` is the envelope gradient on both backends.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import epa, gjk_distance
from .native_library import POSED_SIGNED_TARGETS as _TARGETS
from .native_library import check_backend, dispatch
from .posed import checked_operands, differentiable, face_results, gathered, valid_pose
from .signed_distance import signed_query
from .support import posed, spread


class PosedSignedResult(NamedTuple):
    """Results of M posed signed-distance queries (more leading axes under `jax.vmap`)."""

    signed_distance: jax.Array
    """(M,) metres: positive only where GJK certified the separation (its certified
    lower bound where it did not converge: never more than the true distance), else
    minus the penetration depth (<= 0); NaN for non-finite input or an invalid index,
    +inf where not `need`; differentiable in the table, rotations and translations (the
    derivative of the distance of the face `ia`, `ib`, `lam`)."""
    lower_bound: jax.Array
    """(M,) GJK's certified lower bound on the distance, metres (+inf where not `need`)."""
    converged: jax.Array
    """(M,) bool: GJK converged (apart) or EPA's bracket closed (inside); True where
    not `need`."""
    ia: jax.Array
    """(M, 4) int32 vertex indices into `table[col_a]` of the face that gives the value."""
    ib: jax.Array
    """(M, 4) int32 vertex indices into `table[col_b]`."""
    lam: jax.Array
    """(M, 4) its barycentric weights (0 where unused)."""


def posed_signed_distance(
    table,
    col_a,
    rot_a,
    trans_a,
    col_b,
    rot_b,
    trans_b,
    need=None,
    pose_a=None,
    pose_b=None,
    *,
    iterations: int = gjk_distance.DEFAULT_ITERATIONS,
    epa_iterations: int = epa.DEFAULT_ITERATIONS,
    backend: str | None = None,
) -> PosedSignedResult:
    """Signed distances between M pairs of posed colliders (see the module docstring).

    Args:
      table: (C, V, 3) every collider's vertices in its link frame, metres, float32 or
        float64 (the dtype of the queries).
      col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, pose_a, pose_b: as
        `posed.posed_gjk`: (M,) collider indices, (P, 3, 3) rotations and (P, 3)
        translations (metres) of the link frames, (M,) bool queries to run, (M,) pose
        indices.
      iterations: static GJK iteration bound, 1 to `gjk_distance.MAX_ITERATIONS`.
      epa_iterations: static EPA iteration bound, 1 to `gjk_distance.MAX_ITERATIONS`.
      backend: None (native on CPU where built, else JAX), "native" or "jax".

    Returns:
      `PosedSignedResult`, each field with leading axis (M,).

    Raises:
      ValueError: a malformed argument (named in the message), as `posed_gjk`; or
        backend="native" where the kernel is not available.
    """
    ops = checked_operands(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, pose_a,
                           pose_b)  # fmt: skip
    gjk_distance.check_iterations(iterations)
    gjk_distance.check_iterations(epa_iterations)
    check_backend(backend)

    def native(*args):
        return _native_kernel(*args, iterations=iterations, epa_iterations=epa_iterations)

    def reference(*args):
        return _jax_kernel(*args, iterations=iterations, epa_iterations=epa_iterations)

    frozen = [jax.lax.stop_gradient(x) for x in ops]
    raw = dispatch(backend, native, reference, *frozen)
    value = differentiable(True, raw.signed_distance, *ops, raw.ia, raw.ib, raw.lam)
    return raw._replace(signed_distance=value)


def _native_kernel(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, pose_a, pose_b,
                   *, iterations, epa_iterations) -> PosedSignedResult:  # fmt: skip
    """The XLA FFI custom call (CPU): raw results, `signed_distance` not differentiable."""
    m, dtype = col_a.shape[0], table.dtype
    call = jax.ffi.ffi_call(
        _TARGETS[np.dtype(dtype)][0],
        PosedSignedResult(
            signed_distance=jax.ShapeDtypeStruct((m,), dtype), **face_results(m, dtype)
        ),
        vmap_method="expand_dims",
    )
    return PosedSignedResult(*call(
        table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, pose_a, pose_b,
        iterations=np.int64(iterations),
        epa_iterations=np.int64(epa_iterations),
        horizon=np.int64(epa.HORIZON),
        tolerance_eps=np.float64(gjk_distance.TOLERANCE_EPS),
        relative_gap_eps=np.float64(gjk_distance.RELATIVE_GAP_EPS),
        axis=np.asarray(epa._AXIS, np.float64),
        ring=np.asarray(epa._RING_ANGLES, np.float64),
    ))  # fmt: skip


def _jax_kernel(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, pose_a, pose_b, *,
                iterations, epa_iterations) -> PosedSignedResult:  # fmt: skip
    """The pure-JAX reference: `signed_distance.signed_query` on the posed hulls, vmapped."""
    n_colliders = table.shape[0]
    valid = (col_a >= 0) & (col_a < n_colliders) & (col_b >= 0) & (col_b < n_colliders)
    valid &= valid_pose(pose_a, rot_a) & valid_pose(pose_b, rot_b)
    rot_a, trans_a = gathered(rot_a, trans_a, pose_a)
    rot_b, trans_b = gathered(rot_b, trans_b, pose_b)
    mean, radius = spread(table)

    def one(ka, ra, ta, kb, rb, tb):
        hull_a = posed(table[ka], ra, ta, mean[ka], radius[ka])
        hull_b = posed(table[kb], rb, tb, mean[kb], radius[kb])
        return signed_query(hull_a, hull_b, None, iterations, epa_iterations)

    res, ia, ib, lam = jax.vmap(one)(col_a, rot_a, trans_a, col_b, rot_b, trans_b)
    run = need & valid
    face = run[:, None]
    return PosedSignedResult(
        signed_distance=jnp.where(need, jnp.where(valid, res.signed_distance, jnp.nan), jnp.inf),
        lower_bound=jnp.where(need, jnp.where(valid, res.distance_lower_bound, 0.0), jnp.inf),
        converged=jnp.where(need, res.converged & valid, True),
        ia=jnp.where(face, ia, 0),
        ib=jnp.where(face, ib, 0),
        lam=jnp.where(face, lam, 0.0),
    )
