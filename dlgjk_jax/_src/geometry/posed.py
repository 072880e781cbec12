"""GJK distances between posed colliders, M queries at once, with a native CPU lowering.

Query m is `gjk(pose_points(table[col_a[m]], rot_a[pose_a[m]], trans_a[pose_a[m]]),
pose_points(table[col_b[m]], rot_b[pose_b[m]], trans_b[pose_b[m]]))` of `gjk_distance.py`
(pose_a = pose_b = arange(M) by default: one pose per query; given, they index tables of
poses, so M queries at n states read n * C poses, not 2 M gathered ones) (Gilbert,
Johnson, Keerthi 1988; the sub-algorithm of Montanari et al. 2017): the same
recentring (`centre`), default tolerance, sub-algorithm, stopping rules, certified
lower bound and `finish` rules, for the queries where `need` holds. The others are
skipped: distance and lower bound +inf, converged True, 0 iterations (they are never
an arm pair's minimum and never collide), as `exact._compacted_gjk` treats them.

Backends, one contract (the same arguments, shapes, dtypes and results):
  * "jax": the reference, the vmapped pure-JAX kernel (`gjk_distance.init`,
    `iterate`, `finish`) on the posed hulls (`support.Posed`: support points found in
    each collider's own frame, as the native kernel does); every platform. Its default
    tolerance takes the largest coordinate from `support.scale`'s bound, the same
    tolerance wherever that bound is <= 1 m, else at most the bound's excess larger;
    the certified lower bound does not depend on it.
  * "native": the XLA FFI custom call `dlgjk_posed_gjk_f32` / `_f64` (C++17,
    `geometry/native/gjk_posed.cc`, built by setup.py as
    `dlgjk_jax._src.geometry._gjk_native`), CPU only. It finds support points in each
    collider's own frame (only the search direction is rotated, not the V vertices
    posed) and shares the queries over `DLGJK_THREADS` (default: all cores) threads.
    It rounds as the Python text does, without XLA's fused multiply-adds, so results
    agree with "jax" to rounding, not bit for bit.
  * None: "native" on CPU where the extension loaded (`jax.lax.platform_dependent`,
    so one traced function still runs anywhere), else "jax".

Gradients stay in JAX: the kernels return the final face's vertex indices `ia`, `ib`
and weights `lam`, and the derivative of `distance` is that of its recomputation from
the (differentiable) inputs with them fixed, exactly as `gjk_distance.finish`
recomputes it (a `jax.custom_jvp`: the value is the kernel's, and the recomputation
runs only where something is differentiated), so `jax.grad` works the same on both
backends.

Batching: `posed_gjk` is already batched over M; `jax.vmap` over it adds leading axes,
which the custom call takes in one call (vmap_method="expand_dims": an operand without
the axis gets a size-1 one, and the kernel broadcasts it, so a shared table is not
copied per batch element).

Check mode (`free_tolerance` given): a query also stops, converged, as soon as its
certified lower bound exceeds `free_tolerance` -- its verdict `converged &
(lower_bound > free_tolerance)` is then final, and its distance is only an upper bound.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import gjk_distance
from .gjk_distance import DEFAULT_ITERATIONS
from .native_library import POSED_GJK_TARGETS as _TARGETS
from .native_library import check_backend, dispatch
from .support import pose_points, posed, spread


class PosedGJKResult(NamedTuple):
    """Results of M posed GJK queries (more leading axes under `jax.vmap`)."""

    distance: jax.Array
    """(M,) distance between the posed hulls, metres: 0 on overlap, NaN for non-finite
    input or an invalid collider index, +inf where not `need`; differentiable in the
    table, rotations and translations."""
    lower_bound: jax.Array
    """(M,) certified lower bound on the distance, metres, >= 0 (+inf where not `need`)."""
    converged: jax.Array
    """(M,) bool: the duality gap closed (or the origin is enclosed, or in check mode the
    separation is certified); True where not `need`."""
    ia: jax.Array
    """(M, 4) int32 final face's vertex indices into `table[col_a]` (0 where unused)."""
    ib: jax.Array
    """(M, 4) int32 final face's vertex indices into `table[col_b]`."""
    lam: jax.Array
    """(M, 4) barycentric weights of the nearest point on the final face (0 where unused)."""
    iterations: jax.Array
    """(M,) int32 GJK iterations used (0 where not `need` or not iterated)."""


def posed_gjk(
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
    iterations: int = DEFAULT_ITERATIONS,
    free_tolerance: float | None = None,
    backend: str | None = None,
) -> PosedGJKResult:
    """GJK between M pairs of posed colliders (see the module docstring).

    Args:
      table: (C, V, 3) every collider's vertices in its link frame, metres, padded by
        repeating a vertex; float32 or float64 (integers are read as the default float).
        Its dtype is the dtype of the queries.
      col_a: (M,) integer collider index of each query's shape A, in [0, C). Checked
        when concrete; a traced one out of range gives distance NaN, lower bound 0,
        not converged.
      rot_a: (P_a, 3, 3) rotations of shape A's link frame: world = rot_a @ p + trans_a;
        P_a = M without `pose_a` (query m's pose is rot_a[m]).
      trans_a: (P_a, 3) translations of shape A's link frame, metres.
      col_b: (M,) integer collider index of shape B.
      rot_b: (P_b, 3, 3) rotations of shape B's link frame.
      trans_b: (P_b, 3) translations of shape B's link frame, metres.
      need: (M,) bool, the queries to run (default all).
      pose_a: (M,) integer index into rot_a / trans_a of each query's pose of shape A,
        in [0, P_a) (default arange(M), then P_a must be M). Checked when concrete; a
        traced one out of range gives the result of a bad collider index.
      pose_b: (M,) the same for shape B.
      iterations: static maximum number of GJK iterations per query, >= 1.
      free_tolerance: static; check mode (see the module docstring), metres, >= 0.
      backend: None (native on CPU where built, else JAX), "native" or "jax".

    Returns:
      `PosedGJKResult`, each field with leading axis (M,).

    Raises:
      ValueError: a malformed argument (named in the message): shapes, dtypes, a
        concrete collider or pose index out of range, `iterations`, `free_tolerance`, or
        `backend`; or backend="native" where the kernel is not available.
    """
    ops = checked_operands(
        table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, pose_a, pose_b
    )
    gjk_distance.check_iterations(iterations)
    if free_tolerance is not None:
        free_tolerance = float(free_tolerance)
        if not np.isfinite(free_tolerance) or free_tolerance < 0:
            raise ValueError(f"free_tolerance must be a finite number >= 0 (metres), got "
                             f"{free_tolerance!r}")  # fmt: skip
    check_backend(backend)

    def native(*args):
        return _native_kernel(*args, iterations=iterations, free_tolerance=free_tolerance)

    def reference(*args):
        return _jax_kernel(*args, iterations=iterations, free_tolerance=free_tolerance)

    frozen = [jax.lax.stop_gradient(x) for x in ops]
    raw = dispatch(backend, native, reference, *frozen)
    return raw._replace(distance=differentiable(False, raw.distance, *ops, raw.ia, raw.ib, raw.lam))


def checked_operands(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, pose_a, pose_b):
    """The operands as JAX arrays, checked: (C, V, 3) float32/float64 table, (M,) int32
    collider indices, (P, 3, 3) and (P, 3) pose tables in the table's dtype, (M,) bool
    need, (M,) int32 pose indices (arange(M) where not given)."""
    table = jnp.asarray(table)
    if not jnp.issubdtype(table.dtype, jnp.floating):
        table = table.astype(jnp.result_type(float))
    if table.dtype not in _TARGETS:
        raise ValueError(f"table must be float32 or float64, got {table.dtype}")
    if table.ndim != 3 or table.shape[-1] != 3 or 0 in table.shape:
        raise ValueError(
            f"table must be a (C, V, 3) array of link-frame vertices with C, V >= 1, got "
            f"shape {table.shape}"
        )
    col_a, col_b = jnp.asarray(col_a), jnp.asarray(col_b)
    if col_a.ndim != 1:
        raise ValueError(f"col_a must be an (M,) array of collider indices, got {col_a.shape}")
    m = col_a.shape[0]
    if need is None:
        need = jnp.ones(m, bool)
    need = jnp.asarray(need)
    n_poses = {"a": _pose_count("a", rot_a, pose_a, m), "b": _pose_count("b", rot_b, pose_b, m)}
    pose_of = {"a": pose_a, "b": pose_b}
    out = {"table": table}
    for name, x, shape in (
        ("col_a", col_a, (m,)),
        ("rot_a", rot_a, (n_poses["a"], 3, 3)),
        ("trans_a", trans_a, (n_poses["a"], 3)),
        ("col_b", col_b, (m,)),
        ("rot_b", rot_b, (n_poses["b"], 3, 3)),
        ("trans_b", trans_b, (n_poses["b"], 3)),
        ("need", need, (m,)),
        ("pose_a", jnp.arange(m, dtype=jnp.int32) if pose_a is None else pose_a, (m,)),
        ("pose_b", jnp.arange(m, dtype=jnp.int32) if pose_b is None else pose_b, (m,)),
    ):
        x = jnp.asarray(x)
        if x.shape != shape:
            indexed = name[:-2] in ("rot", "trans") and pose_of[name[-1]] is not None
            what = f"pose_{name[-1]} indexes its poses" if indexed else (
                f"M = {m} queries, the length of col_a")  # fmt: skip
            raise ValueError(f"{name} must have shape {shape} ({what}), got {x.shape}")
        if name.startswith(("col", "pose")):
            if not jnp.issubdtype(x.dtype, jnp.integer):
                raise ValueError(f"{name} must hold integer indices, got {x.dtype}")
            if name.startswith("col"):
                _check_indices(name, x, table.shape[0], "collider", "the table has")
            else:
                _check_indices(name, x, n_poses[name[-1]], "pose", f"rot_{name[-1]} has")
            x = x.astype(jnp.int32)
        elif name == "need":
            if x.dtype != jnp.bool_:
                raise ValueError(f"need must be a bool array, got {x.dtype}")
        else:
            if not jnp.issubdtype(x.dtype, jnp.floating) and not jnp.issubdtype(
                x.dtype, jnp.integer
            ):
                raise ValueError(f"{name} must be a real array, got {x.dtype}")
            x = x.astype(table.dtype)
        out[name] = x
    return tuple(out.values())


def _pose_count(side: str, rot, pose, m: int) -> int:
    """P, the number of poses of shape `side` ("a" or "b"): M without pose indices, else
    the length of the (P, 3, 3) rotation table they index (checked)."""
    if pose is None:
        return m
    shape = jnp.shape(rot)
    if len(shape) != 3 or shape[1:] != (3, 3):
        raise ValueError(
            f"rot_{side} must be a (P, 3, 3) table of rotations (pose_{side} indexes it), "
            f"got {shape}"
        )
    return shape[0]


def _check_indices(name, index, size, what, holder) -> None:
    if isinstance(index, jax.core.Tracer):
        return
    values = np.asarray(index)
    bad = (values < 0) | (values >= size)
    if np.any(bad):
        raise ValueError(
            f"{name} holds {what} index {values[bad][0]} outside [0, {size}) "
            f"({holder} {size} {what}s)"
        )


def face_results(m: int, dtype) -> dict:
    """The custom-call results a posed kernel (`posed_gjk`, `posed_signed_distance`)
    returns beside its value, for M queries: `lower_bound` (M,) of `dtype`, metres;
    `converged` (M,) bool; the face, `ia` and `ib` (M, 4) int32 and `lam` (M, 4) of
    `dtype`."""
    index = jax.ShapeDtypeStruct((m, 4), jnp.int32)
    return dict(
        lower_bound=jax.ShapeDtypeStruct((m,), dtype),
        converged=jax.ShapeDtypeStruct((m,), jnp.bool_),
        ia=index,
        ib=index,
        lam=jax.ShapeDtypeStruct((m, 4), dtype),
    )


def _native_kernel(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, pose_a, pose_b,
                   *, iterations, free_tolerance) -> PosedGJKResult:  # fmt: skip
    """The XLA FFI custom call (CPU): raw results, `distance` not differentiable."""
    m, dtype = col_a.shape[0], table.dtype
    call = jax.ffi.ffi_call(
        _TARGETS[np.dtype(dtype)][0],
        PosedGJKResult(
            distance=jax.ShapeDtypeStruct((m,), dtype),
            **face_results(m, dtype),
            iterations=jax.ShapeDtypeStruct((m,), jnp.int32),
        ),
        vmap_method="expand_dims",
    )
    return PosedGJKResult(*call(
        table,
        col_a,
        rot_a,
        trans_a,
        col_b,
        rot_b,
        trans_b,
        need,
        pose_a,
        pose_b,
        iterations=np.int64(iterations),
        tolerance_eps=np.float64(gjk_distance.TOLERANCE_EPS),
        relative_gap_eps=np.float64(gjk_distance.RELATIVE_GAP_EPS),
        check_only=free_tolerance is not None,
        free_tolerance=np.float64(free_tolerance or 0.0),
    ))  # fmt: skip


def _jax_kernel(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, pose_a, pose_b, *,
                iterations, free_tolerance) -> PosedGJKResult:  # fmt: skip
    """The pure-JAX reference: `gjk` of `gjk_distance.py` on the posed hulls (support
    points found in each hull's own frame, `support.Posed`), vmapped."""
    n_colliders = table.shape[0]
    valid = (col_a >= 0) & (col_a < n_colliders) & (col_b >= 0) & (col_b < n_colliders)
    valid &= valid_pose(pose_a, rot_a) & valid_pose(pose_b, rot_b)
    rot_a, trans_a = gathered(rot_a, trans_a, pose_a)
    rot_b, trans_b = gathered(rot_b, trans_b, pose_b)

    mean, radius = spread(table)  # (C, 3), (C,): once per collider, not per query

    def one(ka, ra, ta, kb, rb, tb):
        hull_a = posed(table[ka], ra, ta, mean[ka], radius[ka])
        hull_b = posed(table[kb], rb, tb, mean[kb], radius[kb])
        a, b, tol = gjk_distance.constants(hull_a, hull_b, None)
        state = gjk_distance.init(a, b)
        state = gjk_distance.iterate(a, b, state, tol, iterations, free_tolerance)
        res = gjk_distance.finish(hull_a, hull_b, state)
        return PosedGJKResult(
            distance=res.distance,
            lower_bound=res.distance_lower_bound,
            converged=res.converged,
            ia=state.ia,
            ib=state.ib,
            lam=state.lam,
            iterations=state.i,
        )

    raw = jax.vmap(one)(col_a, rot_a, trans_a, col_b, rot_b, trans_b)
    return _masked(raw, need, valid)


def valid_pose(pose, rot):
    """(M,) bool: the pose indices inside [0, P) of the (P, 3, 3) table `rot`."""
    return (pose >= 0) & (pose < rot.shape[0])


def gathered(rot, trans, pose):
    """(M, 3, 3), (M, 3): the poses of the queries (indices clamped into the table; an
    empty table gives identity poses, every index being invalid)."""
    if rot.shape[0] == 0:
        rot = jnp.eye(3, dtype=rot.dtype)[None]
        trans = jnp.zeros((1, 3), trans.dtype)
    idx = jnp.clip(pose, 0, rot.shape[0] - 1)
    return rot[idx], trans[idx]


def _masked(raw: PosedGJKResult, need, valid) -> PosedGJKResult:
    """The native kernel's rules for skipped queries and invalid collider indices."""
    inf = jnp.asarray(jnp.inf, raw.distance.dtype)
    invalid = ~valid
    face = (need & valid)[:, None]
    return PosedGJKResult(
        distance=jnp.where(need, jnp.where(invalid, jnp.nan, raw.distance), inf),
        lower_bound=jnp.where(need, jnp.where(invalid, 0.0, raw.lower_bound), inf),
        converged=jnp.where(need, raw.converged & valid, True),
        ia=jnp.where(face, raw.ia, 0),
        ib=jnp.where(face, raw.ib, 0),
        lam=jnp.where(face, raw.lam, 0.0),
        iterations=jnp.where(need & valid, raw.iterations, 0),
    )


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def differentiable(signed: bool, value, table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need,
                   pose_a, pose_b, ia, ib, lam):  # fmt: skip
    """(M,) a kernel's `value`, with the derivative of its recomputation (`_recomputed`)
    in the table and the poses (the recomputation runs only where something is
    differentiated). `signed` (static): `value` is a signed distance, whose magnitude
    the face (ia, ib, lam) gives and whose sign stays (`posed_signed.py`); else a
    distance >= 0."""
    return value


@differentiable.defjvp
def _differentiable_jvp(signed, primals, tangents):
    value, table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need = primals[:9]
    pose_a, pose_b, ia, ib, lam = primals[9:]
    _, t_table, _, t_rot_a, t_trans_a, _, t_rot_b, t_trans_b = tangents[:8]

    def recomputed(table, rot_a, trans_a, rot_b, trans_b):
        rot_a, trans_a = gathered(rot_a, trans_a, pose_a)
        rot_b, trans_b = gathered(rot_b, trans_b, pose_b)
        size = jnp.abs(value) if signed else value
        out = _recomputed(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, size, ia,
                          ib, lam)  # fmt: skip
        return jnp.where(value < 0, -out, out) if signed else out

    _, tangent = jax.jvp(
        recomputed,
        (table, rot_a, trans_a, rot_b, trans_b),
        (t_table, t_rot_a, t_trans_a, t_rot_b, t_trans_b),
    )
    return value, tangent


def _recomputed(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b, need, distance, ia, ib,
                lam):  # fmt: skip
    """(M,) distance, metres, differentiable: `gjk_distance.finish`'s recomputation from
    the input coordinates, the kernel's final face (ia, ib, lam) fixed, in the pair's
    frame (`centre`); the kernel's `distance` decides where it is 0, NaN or +inf."""
    last = table.shape[0] - 1
    ka, kb = jnp.clip(col_a, 0, last), jnp.clip(col_b, 0, last)
    lam = jax.lax.stop_gradient(lam)
    on_a = pose_points(table[ka[:, None], ia], rot_a, trans_a)  # (M, 4, 3)
    on_b = pose_points(table[kb[:, None], ib], rot_b, trans_b)
    first_a = pose_points(table[ka, :1], rot_a, trans_a)[:, 0]  # (M, 3)
    first_b = pose_points(table[kb, :1], rot_b, trans_b)[:, 0]
    c = jax.vmap(gjk_distance.centre)(first_a[:, None], first_b[:, None])
    near_a = jax.vmap(jnp.matmul)(lam, on_a - c[:, None])
    near_b = jax.vmap(jnp.matmul)(lam, on_b - c[:, None])
    v = near_a - near_b
    vv = jax.vmap(jnp.dot)(v, v)
    positive = (distance > 0) & (vv > 0)
    recomputed = jnp.where(positive, jnp.sqrt(jnp.where(positive, vv, 1.0)), 0.0)
    recomputed = jnp.where(jnp.isnan(distance), jnp.nan, recomputed)
    return jnp.where(need, recomputed, jnp.inf)
