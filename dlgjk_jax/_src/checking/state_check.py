"""One state's verdict through one direct native call, without JAX's dispatch: the
real-time guard's exact step.

`StateCheck(robot, pairs)` holds the robot's static tables as C-contiguous NumPy
arrays; each call passes the (n_joints,) state and the (n_pairs,) arm pairs to check
to the extension's plain C entry `DlgjkStateCollidesF32` (`geometry/native/direct.cc`,
through ctypes). That entry runs the code of the two custom calls of the native
`exact_check`: the colliders' poses (`kinematics.link_poses`), then the fused check of
`geometry.grouped.grouped_check` in check mode. Verdicts are therefore those of
`learning.guard.guard_exact` on the native backend, which the tests hold it to, and,
through them, coal's.

With a `FirstLevelTables` (built by `learning.guard` from its models), the same
object also runs the guard's first level in C (`at_risk`, the entry
`DlgjkFirstLevelF32`: reduced coordinates, grid rounding, DLNet, the threshold) and a
whole guard step, first level then exact step, in one call (`guard_step`,
`DlgjkGuardStepF32`): the fewer Python and NumPy calls a command makes, the less it
pays when it runs with cold caches every 20 ms.

Only for float32 states on a CPU with the native kernel built (`available()`); the
guard falls back to its jitted call elsewhere.
"""

from __future__ import annotations

import ctypes
from typing import NamedTuple

import numpy as np

from ..geometry import capsule, gjk_distance
from ..geometry.gjk_distance import DEFAULT_ITERATIONS
from ..geometry.native_library import native_library
from ..robots.kinematics import link_tables, robot_centre
from ..robots.types import Robot
from .colliders import GROUPED_TABLES, collider_tables, pair_tables, used_colliders
from .exact import free_tolerance
from .limits import checked_limits

_POINTER, _SIZE, _REAL = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double
_ARGTYPES = (
    [_POINTER, _SIZE]  # q, J
    + [_POINTER, _POINTER, _POINTER, _SIZE]  # links, transforms, motion, L
    + [_POINTER]  # collider_links
    + [_POINTER, _SIZE, _SIZE]  # table, C, V
    + [_POINTER] * 4  # center, radius, segment, capsule_radius
    + [_POINTER, _POINTER, _POINTER, _SIZE]  # col_a, col_b, owner, K
    + [_POINTER, _SIZE]  # check, G
    + [_SIZE, _REAL, _REAL, _REAL, _REAL]  # iterations, the constants, free_tolerance
)


_FIRST_ARGTYPES = (
    [_POINTER, _SIZE]  # q, J
    + [_POINTER, _POINTER, _POINTER]  # joints, grid, rounded
    + [_POINTER, _SIZE, _POINTER]  # params, N, param_offset
    + [_POINTER, _SIZE, _POINTER, _SIZE]  # widths, W, logit_k, P
)
_GUARD_ARGTYPES = (
    [_POINTER, _SIZE, _POINTER, _POINTER, _POINTER, _POINTER]  # q, J, the limits
    + _FIRST_ARGTYPES[2:]
    + [_POINTER, _POINTER, _POINTER, _SIZE, _POINTER]  # links .. collider_links
    + [_POINTER, _SIZE, _SIZE]
    + [_POINTER] * 4  # table, C, V, the four bound tables
    + [_POINTER, _POINTER, _POINTER, _SIZE, _SIZE]  # col_a, col_b, owner, K, n_always
    + [_SIZE, _REAL, _REAL, _REAL, _REAL]  # iterations, the constants, free_tolerance
)
GUARD_NO_RISK, GUARD_CERTIFIED_FREE, GUARD_REFUSED, GUARD_INVALID = 0, 1, 2, 3
"""What `guard_step` returns: no pair at risk; pairs at risk, all certified free by
the exact step; some pair colliding or not certified (or the float32 command outside
the limits); the command as given NaN, infinite or outside its limits."""


class FirstLevelTables(NamedTuple):
    """A guard's first level as plain arrays, per arm pair p (`learning.guard` builds
    them from its models; the C entry's rule is in `geometry/native/direct.cc`)."""

    joints: np.ndarray
    """(P, 4) int32: lift_a, shoulder_a, lift_b, shoulder_b joint indices."""
    grid: np.ndarray
    """(P, 5, 3) float32: lower, step, top (last index), center, half range per axis
    of [Hvalue, shoulder_a, shoulder_b] (m, rad)."""
    rounded: np.ndarray
    """(P,) bool: the network sees grid-rounded coordinates (certified mode)."""
    params: np.ndarray
    """(N,) float32: every network's layers, kernel (row-major) then bias."""
    param_offset: np.ndarray
    """(P,) int64: where pair p's network starts in `params`."""
    widths: np.ndarray
    """(P, W) int32: each network's layer widths, 3 first and 1 last."""
    logit_k: np.ndarray
    """(P,) float64: "no risk" iff the logit is > it."""


def available() -> bool:
    """True where the native library is loaded and in use (not `DLGJK_NATIVE=0`)."""
    return native_library() is not None


class StateCheck:
    """`collides(q, check)` for one float32 state of a robot's arm pairs `pairs`."""

    def __init__(
        self,
        robot: Robot,
        pairs,
        *,
        iterations: int = DEFAULT_ITERATIONS,
        first_level: FirstLevelTables | None = None,
    ):
        """Args:
        robot: the robot.
        pairs: the arm pairs, in the order of `check`.
        iterations: GJK iteration bound.
        first_level: the first level of the first P pairs (for `at_risk` and
          `guard_step`); the pairs after them have none and are at risk in every
          command (a scene's pairs).

        Raises:
          RuntimeError: the native library is not available (see `available`).
          ValueError: `first_level` tables of the wrong shapes or dtypes.
        """
        lib = native_library()
        if lib is None:
            raise RuntimeError("StateCheck needs the native kernel (see dlgjk_jax.backend_info())")
        self._function = lib.DlgjkStateCollidesF32
        self._function.argtypes = _ARGTYPES
        self._function.restype = ctypes.c_int
        self._pair_function = lib.DlgjkPairVerdictsF32
        self._pair_function.argtypes = _ARGTYPES[:-7] + _ARGTYPES[-5:] + [_POINTER]  # no check, G
        self._pair_function.restype = ctypes.c_int
        f32, i32 = np.float32, np.int32
        pairs = tuple(tuple(p) for p in pairs)
        used = list(used_colliders(robot, pairs))
        col_a, col_b, owner, _ = pair_tables(robot, pairs)
        links, transforms, motion = link_tables(robot, tuple(robot_centre(robot)))
        tables = collider_tables(robot)
        self._arrays = {  # kept alive: the pointers below point into them
            "links": np.ascontiguousarray(links, i32),
            "transforms": np.ascontiguousarray(transforms, f32),
            "motion": np.ascontiguousarray(motion, f32),
            "collider_links": np.ascontiguousarray(tables["link"][used], i32),
            **{name: np.ascontiguousarray(tables[name][used], f32) for name in GROUPED_TABLES},
            "col_a": np.ascontiguousarray(col_a, i32),
            "col_b": np.ascontiguousarray(col_b, i32),
            "owner": np.ascontiguousarray(owner, i32),
            "no_groups": np.zeros(len(owner), i32),  # pair_verdicts: one group
        }
        n_links, (n_col, n_vert), k = len(robot.links), tables["points"][used].shape[:2], len(col_a)
        _check_tables(self._arrays, n_links, n_col, n_vert, k)
        a = {name: x.ctypes.data for name, x in self._arrays.items()}
        self.n_joints, self.n_pairs = robot.n_joints, len(pairs)
        self._statics = (
            (a["links"], a["transforms"], a["motion"], n_links, a["collider_links"]),
            (a["points"], n_col, n_vert, a["center"], a["radius"], a["segment"]),
            (a["capsule_radius"], a["col_a"], a["col_b"], a["owner"], k),
        )
        self._pair_statics = (a["capsule_radius"], a["col_a"], a["col_b"], a["no_groups"], k)
        self.n_collider_pairs = k
        self._constants = (
            int(iterations),
            float(gjk_distance.TOLERANCE_EPS),
            float(gjk_distance.RELATIVE_GAP_EPS),
            float(capsule.MARGIN_EPS),
            float(free_tolerance(np.float32)),
        )
        self._first = None
        if first_level is not None:
            self._set_first_level(lib, robot, first_level)

    def _set_first_level(self, lib, robot: Robot, first_level: FirstLevelTables) -> None:
        """The first level's C entries and tables, for `at_risk` and `guard_step`: it
        covers the first P pairs; the rest are at risk in every command."""
        self._n_first = len(first_level.logit_k)  # P pairs with a first level
        if not 1 <= self._n_first <= self.n_pairs:
            raise ValueError(f"first_level covers {self._n_first} of {self.n_pairs} pairs")
        self._first = _first_level_arguments(first_level, self._n_first)
        self._first_tables = first_level  # kept alive: the pointers point into it
        self._first_function = lib.DlgjkFirstLevelF32
        self._first_function.argtypes = _FIRST_ARGTYPES + [_POINTER]
        self._first_function.restype = ctypes.c_int
        self._guard_function = lib.DlgjkGuardStepF32
        self._guard_function.argtypes = _GUARD_ARGTYPES
        self._guard_function.restype = ctypes.c_int
        self._robot, self._limit_cache = robot, {}
        limits32 = [np.ascontiguousarray(x) for x in checked_limits(robot, np.float32)]
        self._limits32_arrays = limits32  # kept alive
        self._limits32 = tuple(x.ctypes.data for x in limits32)

    def at_risk(self, q: np.ndarray) -> np.ndarray:
        """(n_pairs,) bool, the first level's verdict for one (n_joints,) float32
        C-contiguous validated state (True: the exact step is needed).

        Raises:
          ValueError: no first level was given, or q is malformed.
          RuntimeError: the native entry refused the first level's tables.
        """
        first_level = self._first_level_input(q)
        risk = np.ones(self.n_pairs, np.bool_)  # the pairs without a first level: at risk
        if self._first_function(q.ctypes.data, self.n_joints, *first_level, risk.ctypes.data) < 0:
            raise RuntimeError("the native first level refused its tables")
        return risk

    def guard_step(self, q: np.ndarray, dtype) -> int:
        """One guard command in one C call: `limits.invalid_values`' rule on q as
        given, the cast to float32, the first level, then the exact step over the
        pairs at risk with `guard_exact`'s float32 limit rule. Returns
        `GUARD_NO_RISK`, `GUARD_CERTIFIED_FREE`, `GUARD_REFUSED` or `GUARD_INVALID`.

        Args:
          q: (n_joints,) float64 C-contiguous, the command's values (continuous joints
            wrapped) converted exactly from `dtype`.
          dtype: the floating dtype the command came in, whose limits apply.

        Raises:
          ValueError: no first level was given, or q is malformed.
          RuntimeError: the native entry refused its tables.
        """
        first_level = self._first_level_input(q, np.float64)
        lower, upper = self._limits(dtype)
        first, second, third = self._statics
        out = self._guard_function(
            q.ctypes.data, self.n_joints, lower.ctypes.data, upper.ctypes.data,
            *self._limits32, *first_level, *first, *second, *third,
            self.n_pairs - self._n_first, *self._constants,
        )  # fmt: skip
        if out < 0:
            raise RuntimeError("the native guard step refused its tables")
        return out

    def _limits(self, dtype) -> tuple[np.ndarray, np.ndarray]:
        """`checked_limits` of `dtype` as float64 C arrays (exact), cached per dtype."""
        key = np.dtype(dtype)
        limits = self._limit_cache.get(key)
        if limits is None:
            limits = tuple(
                np.ascontiguousarray(x, np.float64) for x in checked_limits(self._robot, key)
            )
            self._limit_cache[key] = limits
        return limits

    def _first_level_input(self, q: np.ndarray, dtype=np.float32) -> tuple:
        """The first level's C arguments, after checking q's buffer (ValueError)."""
        if self._first is None:
            raise ValueError("this StateCheck was built without first_level tables")
        _check_buffer("q", q, (self.n_joints,), dtype)
        return self._first

    def collides(self, q: np.ndarray, check: np.ndarray) -> bool:
        """Whether some checked arm pair collides (or cannot be certified free).

        Args:
          q: (n_joints,) float32 C-contiguous joint values, SI units, already
            validated (finite, within limits).
          check: (n_pairs,) bool C-contiguous, the arm pairs to check.

        Raises:
          ValueError: q or check of the wrong shape, dtype or layout.
          RuntimeError: the native entry refused its tables (a malformed robot).
        """
        _check_buffer("q", q, (self.n_joints,), np.float32)
        _check_buffer("check", check, (self.n_pairs,), np.bool_)
        first, second, third = self._statics
        out = self._function(
            q.ctypes.data, self.n_joints, *first, *second, *third,
            check.ctypes.data, self.n_pairs, *self._constants,
        )  # fmt: skip
        if out < 0:
            raise RuntimeError("the native state check refused the robot's tables")
        return bool(out)

    def pair_verdicts(self, q: np.ndarray) -> np.ndarray:
        """(K,) bool, each collider pair's own verdict (True: collides or cannot be
        certified free), K = `n_collider_pairs` in `colliders.pair_tables` order: no
        stop at the first colliding pair (the survey of always-colliding pairs).

        Args:
          q: (n_joints,) float32 C-contiguous joint values, SI units, validated.

        Raises:
          ValueError: q of the wrong shape, dtype or layout.
          RuntimeError: the native entry refused the robot's tables.
        """
        _check_buffer("q", q, (self.n_joints,), np.float32)
        out = np.zeros(self.n_collider_pairs, np.bool_)
        first, second, _ = self._statics
        code = self._pair_function(
            q.ctypes.data, self.n_joints, *first, *second, *self._pair_statics,
            *self._constants, out.ctypes.data,
        )  # fmt: skip
        if code < 0:
            raise RuntimeError("the native pair verdicts refused the robot's tables")
        return out


def _check_buffer(name: str, x: np.ndarray, shape: tuple[int, ...], dtype) -> None:
    """Refuses what the C entry cannot read as a `shape` array of `dtype`."""
    if not isinstance(x, np.ndarray) or x.shape != shape or x.dtype != dtype:
        raise ValueError(f"{name} must be a {np.dtype(dtype).name} array of shape {shape}")
    if not x.flags.c_contiguous:
        raise ValueError(f"{name} must be C-contiguous")


def _check_tables(arrays: dict, n_links: int, n_col: int, n_vert: int, k: int) -> None:
    """The C entry reads each table by the sizes passed beside it: every table must
    have exactly those shapes (RuntimeError otherwise, before any call)."""
    want = {
        "links": (n_links, 4),
        "transforms": (n_links, 2, 3, 4),
        "motion": (n_links, 14),
        "collider_links": (n_col,),
        "points": (n_col, n_vert, 3),
        "center": (n_col, 3),
        "radius": (n_col,),
        "segment": (n_col, 2, 3),
        "capsule_radius": (n_col,),
        "col_a": (k,),
        "col_b": (k,),
        "owner": (k,),
    }
    for name, shape in want.items():
        if arrays[name].shape != shape:
            raise RuntimeError(
                f"StateCheck: table {name} has shape {arrays[name].shape}, not {shape}"
            )


def _first_level_arguments(t: FirstLevelTables, n_pairs: int) -> tuple:
    """The C entry's first-level arguments (pointers and sizes), after checking every
    table's shape and dtype against them (ValueError naming the table)."""
    n_widths = t.widths.shape[-1] if t.widths.ndim == 2 else -1
    want = {
        "joints": ((n_pairs, 4), np.int32),
        "grid": ((n_pairs, 5, 3), np.float32),
        "rounded": ((n_pairs,), np.bool_),
        "params": ((len(t.params),), np.float32),
        "param_offset": ((n_pairs,), np.int64),
        "widths": ((n_pairs, n_widths), np.int32),
        "logit_k": ((n_pairs,), np.float64),
    }
    for name, (shape, dtype) in want.items():
        _check_buffer(f"first_level.{name}", getattr(t, name), shape, dtype)
    return (
        t.joints.ctypes.data, t.grid.ctypes.data, t.rounded.ctypes.data,
        t.params.ctypes.data, len(t.params), t.param_offset.ctypes.data,
        t.widths.ctypes.data, n_widths, t.logit_k.ctypes.data, n_pairs,
    )  # fmt: skip
