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

Only for float32 states on a CPU with the native kernel built (`available()`); the
guard falls back to its jitted call elsewhere.
"""

from __future__ import annotations

import ctypes

import numpy as np

from ..geometry import capsule, gjk_distance
from ..geometry.gjk_distance import DEFAULT_ITERATIONS
from ..geometry.native_library import native_library
from ..robots.kinematics import link_tables, robot_centre
from ..robots.types import Robot
from .colliders import collider_tables, pair_tables, used_colliders
from .exact import free_tolerance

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


def available() -> bool:
    """True where the native library is loaded and in use (not `DLGJK_NATIVE=0`)."""
    return native_library() is not None


class StateCheck:
    """`collides(q, check)` for one float32 state of a robot's arm pairs `pairs`."""

    def __init__(self, robot: Robot, pairs, *, iterations: int = DEFAULT_ITERATIONS):
        """Args:
        robot: the robot.
        pairs: the arm pairs, in the order of `check`.
        iterations: GJK iteration bound.

        Raises:
          RuntimeError: the native library is not available (see `available`).
        """
        lib = native_library()
        if lib is None:
            raise RuntimeError("StateCheck needs the native kernel (see dlgjk_jax.backend_info())")
        self._function = lib.DlgjkStateCollidesF32
        self._function.argtypes = _ARGTYPES
        self._function.restype = ctypes.c_int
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
            **{
                name: np.ascontiguousarray(tables[name][used], f32)
                for name in ("points", "center", "radius", "segment", "capsule_radius")
            },
            "col_a": np.ascontiguousarray(col_a, i32),
            "col_b": np.ascontiguousarray(col_b, i32),
            "owner": np.ascontiguousarray(owner, i32),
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
        self._constants = (
            int(iterations),
            float(gjk_distance.TOLERANCE_EPS),
            float(gjk_distance.RELATIVE_GAP_EPS),
            float(capsule.MARGIN_EPS),
            float(free_tolerance(np.float32)),
        )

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
