"""Helpers the test modules share (no test module imports another): running the CLI
in-process and in a child process, path and trajectory files, near-contact states,
and the dataset tests' processes and locks."""

import contextlib
import io
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import cli
from dlgjk_jax._src.geometry import native_library as _native_library
from dlgjk_jax._src.learning import dataset as ds
from dlgjk_jax._src.learning import grids

from .robot_files import CHUNK

SANITIZED = os.environ.get("DLGJK_SANITIZED") == "1"
"""True in `tools/sanitize_native.py`'s child, where the native kernel runs under ASan and
UBSan: the tests marked `sanitize` then leave out the pure-JAX kernel, which holds no
native code and which the normal run compares on the same states."""
BACKENDS = ("native",) if SANITIZED else ("native", "jax")
"""The kernels a `sanitize` test runs: both, or the native one alone when `SANITIZED`."""


@contextlib.contextmanager
def native_where_built():
    """The native kernel inside the block where it is built, whatever `DLGJK_NATIVE` the
    test set outside it (the default kernel where it is not built): for the reference
    side of a comparison, which then compiles in a fraction of a second."""
    import pytest

    from dlgjk_jax._src.geometry.native_library import native_unavailable_reason

    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("DLGJK_NATIVE", "1")
        if native_unavailable_reason() is not None:  # not built
            patch.delenv("DLGJK_NATIVE")
        yield


# -- the command line, in this process ------------------------------------------------------


def run_cli(args):
    """(exit code, stdout, stderr) of `dlgjk ARGS`."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main(args)
    return rc, out.getvalue(), err.getvalue()


def run_json(args):
    """(exit code, parsed stdout) of `dlgjk ARGS --json`."""
    rc, out, _ = run_cli([*args, "--json"])
    return rc, json.loads(out)


def grid_states(robot, rng, n, *, off_grid=True):
    """Random DL-Train grid states of each pair (n per pair), moved off the grid by up
    to half a motor step unless `off_grid` is False."""
    out = []
    for pair in robot.pairs:
        grid = grids.dl_train_grid(robot, pair)
        q = grid.configurations(robot, rng.integers(0, grid.size, n), np.float64)
        if off_grid:
            q += rng.uniform(-0.5, 0.5, q.shape) * robot.step
        out.append(np.clip(q, robot.lower, robot.upper))
    return np.concatenate(out).astype(np.float32)


def near_contact_states(robot, rng, n):
    """Random grid states of each pair, moved off the grid by up to half a step."""
    return grid_states(robot, rng, n)


def colliding_path(robot, rng, pair=("LF", "RF"), states=12):
    """A path from a state free by >= 2 cm through a colliding waypoint to another such
    state (linear in joint space on both legs), moving only the pair's lifts and
    shoulders; other joints at mid-range."""

    def sample(n):
        q = np.tile((robot.lower + robot.upper) / 2, (n, 1))
        for arm in pair:
            for joint in ("lift", "shoulder"):
                j = robot.joint_index(arm, joint)
                q[:, j] = rng.uniform(robot.lower[j], robot.upper[j], n)
        return q, dlgjk_jax.exact_check(robot, q.astype(np.float32))

    q, res = sample(256)
    free = q[~res.collision & (res.distance > 0.02)]  # every arm pair free by 2 cm
    hit = q[res.pair_collision[:, robot.pair_index(pair)]]
    a, b, c = free[0], free[1], hit[0]
    t = np.linspace(0, 1, states // 2, endpoint=False)[:, None]
    legs = [(1 - t) * a + t * c, (1 - t) * c + t * b, b[None]]
    return np.concatenate(legs).astype(np.float32)


# -- path and trajectory files -------------------------------------------------------------


def _write_csv(path, header, rows):
    path.write_text("\n".join([",".join(header)] + [",".join(map(str, r)) for r in rows]) + "\n")
    return path


def path_file(path, robot, q):
    return _write_csv(path, robot.joint_names, [[f"{v:.9g}" for v in s] for s in q])


FOUR_ARM_YAML = """\
header: 
  seq: 3
  stamp: 
    secs: 1700000000
    nsecs: 123456789
  frame_id: "world"
joint_names: [RF.shoulder, LF.shoulder, gripper_joint, LF.lift, RF.lift, LS.lift, LS.shoulder, LS.elbow, LS.wrist, LF.elbow, LF.wrist, RF.elbow, RF.wrist, RS.lift, RS.shoulder, RS.elbow]
points: 
  - 
    positions: [0.0, 0.0, 0.01, 0.2, 0.2, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0]
    velocities: []
    accelerations: []
    effort: []
    time_from_start: 
      secs: 0
      nsecs:         0
  - 
    positions: [-0.8, -0.8, 0.01, 0.2, 0.2, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0]
    velocities: [0.1, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    accelerations: []
    effort: []
    time_from_start: 
      secs: 1
      nsecs: 500000000
  - 
    positions: [-1.2, -1.2, 0.01, 0.2, 0.2, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0]
    velocities: []
    accelerations: []
    effort: []
    time_from_start: 
      secs: 2
      nsecs: 250000000
---
"""  # noqa: E501, W291 (as rostopic prints it)

# The same path as a ROS 2 moveit_msgs/RobotTrajectory from rosbridge (JSON), times in
# sec/nanosec, with an empty multi-DOF part.
FOUR_ARM_JSON = """\
{"op": "publish", "topic": "/planned_trajectory", "msg": {
  "joint_trajectory": {
    "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "world"},
    "joint_names": ["RF.shoulder", "LF.shoulder", "gripper_joint", "LF.lift", "RF.lift",
                    "LS.lift", "LS.shoulder", "LS.elbow", "LS.wrist", "LF.elbow", "LF.wrist",
                    "RF.elbow", "RF.wrist", "RS.lift", "RS.shoulder", "RS.elbow"],
    "points": [
      {"positions": [0.0, 0.0, 0.01, 0.2, 0.2, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0],
       "velocities": [], "accelerations": [], "effort": [],
       "time_from_start": {"sec": 0, "nanosec": 0}},
      {"positions": [-0.8, -0.8, 0.01, 0.2, 0.2, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0],
       "time_from_start": {"sec": 1, "nanosec": 500000000}},
      {"positions": [-1.2, -1.2, 0.01, 0.2, 0.2, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0],
       "time_from_start": {"sec": 2, "nanosec": 250000000}}
    ]
  },
  "multi_dof_joint_trajectory": {"header": {"stamp": {"sec": 0, "nanosec": 0},
    "frame_id": ""}, "joint_names": [], "points": []}
}}
"""  # noqa: E501

# Baxter, ROS 2 `ros2 topic echo` of a moveit_msgs/DisplayTrajectory: both arms swing
# their shoulders (s0) inwards; the mimic finger l_gripper_r_finger_joint is ignored;
# r_gripper_l_finger_joint is pinned by --fixed.
BAXTER_YAML = """\
model_id: baxter
trajectory:
- joint_trajectory:
    header:
      stamp:
        sec: 0
        nanosec: 0
      frame_id: base
    joint_names:
    - head_pan
    - left_s0
    - right_s0
    - left_s1
    - right_s1
    - left_e0
    - right_e0
    - left_e1
    - right_e1
    - left_w0
    - right_w0
    - left_w1
    - right_w1
    - left_w2
    - right_w2
    - l_gripper_l_finger_joint
    - l_gripper_r_finger_joint
    points:
    - positions: [0.1, -0.6, 0.6, -0.3, -0.3, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, -0.01]
      velocities: []
      accelerations: []
      effort: []
      time_from_start:
        sec: 0
        nanosec: 0
    - positions: [0.1, -0.95, 0.95, -0.3, -0.3, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, -0.01]
      velocities: []
      accelerations: []
      effort: []
      time_from_start:
        sec: 0
        nanosec: 800000000
    - positions: [0.1, -1.1, 1.1, -0.3, -0.3, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, -0.01]
      velocities: []
      accelerations: []
      effort: []
      time_from_start:
        sec: 1
        nanosec: 200000000
    - positions: [0.1, -1.2, 1.2, -0.3, -0.3, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, -0.01]
      velocities: []
      accelerations: []
      effort: []
      time_from_start:
        sec: 1
        nanosec: 600000000
  multi_dof_joint_trajectory:
    header:
      stamp:
        sec: 0
        nanosec: 0
      frame_id: ''
    joint_names: []
    points: []
trajectory_start:
  joint_state:
    name: []
    position: []
---
"""  # noqa: E501

FOUR_ARM_FIXED = ["--fixed", "RS.wrist=0.1"]


# -- dataset runs in child processes -------------------------------------------------------


RUN_CLI = """
import os, signal, sys, time
from dlgjk_jax._src.learning import partial_run
from dlgjk_jax import cli

kill_after, wait_for, argv = int(sys.argv[1]), sys.argv[2], sys.argv[3:]
write_chunk, written = partial_run.write_chunk, []


def hooked_write_chunk(path, distance, collision):
    while wait_for and not os.path.exists(wait_for):  # hold the run (and its lock)
        time.sleep(0.05)
    write_chunk(path, distance, collision)
    written.append(path)
    if len(written) == kill_after:  # SIGKILL right after the k-th chunk file appeared
        os.kill(os.getpid(), signal.SIGKILL)


class DyingList(list):
    def __iter__(self):  # SIGKILL half way through streaming the final .npz
        for i, item in enumerate(list.__iter__(self)):
            if i == len(self) // 2:
                os.kill(os.getpid(), signal.SIGKILL)
            yield item


write_npz = partial_run.write_dataset_npz
if kill_after == 0:
    partial_run.write_dataset_npz = lambda f, s, chunks, *a: write_npz(f, s, DyingList(chunks), *a)
partial_run.write_chunk = hooked_write_chunk
sys.exit(cli.main(argv))
"""
"""`python -c RUN_CLI KILL_AFTER WAIT_FOR DLGJK_ARGS...`: the `dlgjk` command, SIGKILLed
after its KILL_AFTER-th chunk file (0: half way through the final .npz; -1: never),
its chunk writes held until the file WAIT_FOR exists (empty: not held)."""
ENV = dict(os.environ, JAX_PLATFORMS="cpu")


def dataset_args(robot, out, *more) -> list[str]:
    """`dlgjk dataset` arguments for the coarse LF-RF dataset, chunks of CHUNK states."""
    return ["dataset", "--robot", robot.source, "--out", str(out), "--chunk-size", str(CHUNK),
            "--check-samples", "0", "--no-progress", *map(str, more)]  # fmt: skip


def start_cli(kill_after: int, args, wait_for="", **popen):
    """Start `RUN_CLI` in a subprocess (a `subprocess.Popen`)."""
    return subprocess.Popen(
        [sys.executable, "-c", RUN_CLI, str(kill_after), str(wait_for), *args], env=ENV, **popen
    )


def assert_same_data(path, robot, reference):
    """The dataset at `path` loads and is bit for bit `reference`'s."""
    got = ds.load_dataset(path, robot)
    assert np.array_equal(got.distance, reference.distance)
    assert np.array_equal(got.collision, reference.collision)
    assert got.distance.tobytes() == reference.distance.tobytes()
    assert got.metadata["sha256"] == reference.metadata["sha256"]
    return got


def hold_locks(paths) -> subprocess.Popen:
    """A process that holds the file locks `paths` until its stdin closes (returned
    once it holds them)."""
    hold = textwrap.dedent(f"""
        import sys
        from filelock import FileLock
        locks = [FileLock(path, timeout=0) for path in {[str(p) for p in paths]!r}]
        for lock in locks:
            lock.acquire()
        print("held", flush=True)
        sys.stdin.read()
    """)
    holder = subprocess.Popen(
        [sys.executable, "-c", hold], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=ENV
    )
    assert holder.stdout.readline() == b"held\n"
    return holder


# MoveIt's newer `.scene` text: one object of three shapes (a box at the object's pose, a
# cylinder 0.1 m along the object's y and 0.2 m up, a tetrahedron mesh), the object
# turned 90 degrees about z.
MOVEIT_SCENE = """\
cell
* bench
0.5 0 0.2
0 0 0.7071068 0.7071068
3
box
0.4 0.2 0.1
0 0 0
0 0 0 1
0 0 0 0
cylinder
0.05 0.3
0.1 0 0.2
0 0 0 1
0.5 0.5 0.5 1
mesh
4 4
0 0 0
0.1 0 0
0 0.1 0
0 0 0.1
0 1 2
0 1 3
0 2 3
1 2 3
0 0 0.5
0 0 0 1
0 0 0 0
0
.
"""


U_OUTER = (0.30, 0.10, 0.20)
U_SLOT = (0.20, 0.12, 0.15)  # through the block in y, open at the top
U_SLOT_Z = 0.04


def u_block():
    """A watertight U-shaped block (a box minus a slot open at the top), metres."""
    import trimesh

    outer = trimesh.creation.box(U_OUTER)
    slot = trimesh.creation.box(U_SLOT)
    slot.apply_translation([0, 0, U_SLOT_Z])
    solid = outer.difference(slot)
    assert solid.is_watertight
    return solid


def in_u(p):
    """(n,) bool: the closed-form U block holds the (n, 3) points."""
    half, slot = np.array(U_OUTER) / 2, np.array(U_SLOT) / 2
    inside = np.all(np.abs(p) <= half, axis=1)
    in_slot = (np.abs(p[:, 0]) < slot[0]) & (p[:, 2] > U_SLOT_Z - slot[2])
    return inside & ~in_slot


def covered(pieces, p, tol=1e-9):
    """(n,) bool: some piece's hull holds each point (its facet planes, from Qhull);
    `pieces` are (m, 3) vertex arrays or objects with `points`."""
    from scipy.spatial import ConvexHull

    out = np.zeros(len(p), bool)
    for piece in pieces:
        eq = ConvexHull(getattr(piece, "points", piece)).equations
        out |= np.all(p @ eq[:, :3].T + eq[:, 3] <= tol, axis=1)
    return out


def survey_srdf(name, folder):
    """The SRDF of the pairs `dlgjk robot`'s survey finds colliding in almost every
    state of `example:NAME` (for robots that ship none), written in `folder`."""
    from dlgjk_jax._src.checking import pair_survey

    robot = dlgjk_jax.load_robot(f"example:{name}")
    lines = pair_survey.srdf_lines(pair_survey.nearly_always_colliding(robot))
    path = folder / f"{name}.srdf"
    path.write_text(
        f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(lines) + "\n</robot>\n"
    )
    return path


needs_native = pytest.mark.skipif(
    not _native_library.native_available(), reason=str(_native_library.native_unavailable_reason())
)
"""Skips a test of the native kernel where it is not built."""


def rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


DEGENERATE = 4  # hull_table's colliders 4 (a point) and 5 (flat)


def hull_table(rng, n_vertices=16):
    """(6, V, 3) colliders: 3 random clouds, one of repeated vertices, one point
    (every vertex the same), one flat (z = 0) polygon."""
    clouds = [rng.normal(size=(n_vertices, 3)) * rng.uniform(0.02, 0.2, 3) for _ in range(3)]
    repeated = np.repeat(rng.normal(size=(n_vertices // 4, 3)) * 0.1, 4, 0)
    point = np.repeat(rng.normal(size=(1, 3)) * 0.05, n_vertices, 0)
    flat = rng.normal(size=(n_vertices, 3)) * [0.1, 0.1, 0.0]
    return np.stack(clouds + [repeated, point, flat])


def hull_queries(dtype, seed, m=600):
    """Random pairs of `hull_table` colliders, posed far apart (0.5 to 50 m), near
    contact (a gap of 1e-5 to 1e-2 m between their extents along a random direction) or
    mostly overlapping (their extents overlapping by 40 to 100 %)."""
    rng = np.random.default_rng(seed)
    table = hull_table(rng)
    col_a, col_b = rng.integers(0, len(table), m), rng.integers(0, len(table), m)
    rot_a = np.stack([rotation(rng) for _ in range(m)])
    rot_b = np.stack([rotation(rng) for _ in range(m)])
    trans_a = rng.normal(size=(m, 3))
    direction = rng.normal(size=(m, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    posed_a = np.einsum("mij,mvj->mvi", rot_a, table[col_a]) + trans_a[:, None]
    local_b = np.einsum("mij,mvj->mvi", rot_b, table[col_b])
    reach_a = np.max(np.einsum("mvi,mi->mv", posed_a - trans_a[:, None], direction), 1)
    reach_b = np.max(np.einsum("mvi,mi->mv", local_b, -direction), 1)
    kind = rng.integers(0, 3, m)  # 0 far, 1 near contact, 2 overlapping
    reach = reach_a + reach_b  # the extents along `direction` touch at this offset
    offset = np.select(
        [kind == 0, kind == 1],
        [reach + rng.uniform(0.5, 50.0, m), reach + 10.0 ** rng.uniform(-5, -2, m)],
        reach * rng.uniform(0.0, 0.6, m),
    )
    trans_b = trans_a + direction * offset[:, None]
    cast = lambda x: x.astype(dtype)  # noqa: E731
    ops = (cast(table), col_a.astype(np.int32), cast(rot_a), cast(trans_a))
    return ops + (col_b.astype(np.int32), cast(rot_b), cast(trans_b))
