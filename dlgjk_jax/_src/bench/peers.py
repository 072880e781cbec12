"""`dlgjk bench peers`: an MJCF robot against MuJoCo's C collision pipeline and MJX, on
the same states, in one run.

The robot (default robosuite's Baxter) is read from its MJCF file; the peers run on
MuJoCo's compile of that same file, with the geom pairs MuJoCo tests (for the whole
robot, the collider pairs we check: the counts are printed side by side).

- dlgjk: `exact_collides` (verdicts; native kernel on CPU) and `exact_check`
  (distances), on all states in one call each, best of `REPEATS`.
- MuJoCo C, one thread: per state `mj_kinematics` then `mj_collision` (what
  `mj_forward` runs for collisions), a Python loop as MuJoCo's users write it.
- MuJoCo C, `threads` threads: the same loop split over a thread pool, one `MjData`
  each (MuJoCo's bindings release the GIL inside its C functions).
- MJX: `jax.jit(jax.vmap(kinematics then collision))` on the first `mjx_states`
  states, CPU; its first call (compilation) reported apart. MJX lacks some geom pairs
  (cylinder against mesh, say), and its mesh collisions take memory in proportion to the
  batch and the meshes' faces; then its row says why, and it is not timed.

Verdicts: a state collides for MuJoCo when a contact it reports has `dist <= 0` (our
"collision" includes touching); every state MuJoCo finds colliding must be one of ours
(`false_free`, must be 0), and the states we call colliding that MuJoCo calls free are
counted (`false_alarms`: our colliders contain MuJoCo's geoms).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import io
import multiprocessing
import platform
import time

import numpy as np

from ..checking import exact, verdicts
from ..robots.types import Robot
from .result import BenchResult
from .timing import best_of

REPEATS = 3


@dataclasses.dataclass(frozen=True)
class PeersResult(BenchResult):
    machine: str
    robot: str
    states: int
    threads: int
    collider_pairs: int
    mujoco_pairs: int
    dlgjk_collides_per_s: float
    dlgjk_check_per_s: float
    mujoco_per_s: float
    mujoco_threads_per_s: float
    mjx_states: int
    mjx_per_s: float | None
    mjx_first_call_s: float | None
    mjx_unsupported: str | None
    ratio_mujoco: float
    ratio_mujoco_threads: float
    ratio_mjx: float | None
    colliding_fraction: float
    false_free: int
    false_alarms: int
    urdf: dict | None = None
    """The URDF section (`urdf_peers`), or None when not run."""

    def text(self) -> str:
        return _text(self.to_json())


def bench_peers(robot: Robot, *, states: int = 2000, threads: int = 2, seed: int = 0,
                urdf_robot: Robot | None = None, motions: int = 200,
                mjx_states: int = 4):  # fmt: skip
    """`dlgjk bench peers` (module docstring): rates in states/s and their ratios.

    Args:
      robot: an MJCF robot (`robot.source` is its file).
      states: uniform states in the joint limits (continuous joints: a full turn).
      threads: MuJoCo's and Pinocchio's thread pool size.
      seed: NumPy seed of the states.
      urdf_robot: a URDF robot for Drake and Pinocchio (`urdf_peers`), or None.
      motions: `bench motions`' motions of `urdf_robot` for Drake's edge check.
      mjx_states: MJX's batch (the first states; 0: MJX not run): its memory grows
        with the batch times the meshes' faces.

    Raises:
      ValueError: the robot is not read from an MJCF file. ImportError: no MuJoCo.
    """
    import mujoco

    from ..mujoco_judge import mujoco_tested_pairs

    if not str(robot.source).lower().endswith((".xml", ".mjcf")):
        raise ValueError(f"bench peers: robot {robot.name!r} is not an MJCF robot")
    model = mujoco.MjModel.from_xml_path(str(robot.source))
    lo, hi = robot.sample_range
    q = np.random.default_rng(seed).uniform(lo, hi, (states, robot.n_joints))
    qpos = np.tile(model.qpos0, (states, 1))
    qpos[:, [model.joint(n).qposadr[0] for n in robot.joint_names]] = q
    q32 = q.astype(np.float32)
    collides = np.asarray(verdicts.exact_collides(robot, q32))  # compiles
    exact.exact_check(robot, q32)  # compiles
    t_collides = best_of(lambda: verdicts.exact_collides(robot, q32), REPEATS)
    t_check = best_of(lambda: exact.exact_check(robot, q32).collision, REPEATS)
    t_one, hit = _best(lambda: _mujoco_loop(mujoco, model, qpos))
    t_pool, _ = _best(lambda: _mujoco_pool(mujoco, model, qpos, threads))
    skipped = {"mjx_per_s": None, "mjx_first_call_s": None, "mjx_unsupported": "not asked for"}
    mjx = _mjx(model, qpos[:mjx_states]) if mjx_states else skipped
    rate = states / t_collides
    return PeersResult.from_figures({
        "machine": f"{platform.processor() or platform.machine()}, "
                   f"{multiprocessing.cpu_count()} CPUs",
        "robot": robot.name, "states": states, "threads": threads,
        "mjx_states": min(mjx_states, states),
        "collider_pairs": robot.n_collider_pairs,
        "mujoco_pairs": len(mujoco_tested_pairs(model)),
        "dlgjk_collides_per_s": rate, "dlgjk_check_per_s": states / t_check,
        "mujoco_per_s": states / t_one, "mujoco_threads_per_s": states / t_pool,
        **mjx, "ratio_mujoco": t_one / t_collides, "ratio_mujoco_threads": t_pool / t_collides,
        "ratio_mjx": None if mjx["mjx_per_s"] is None else rate / mjx["mjx_per_s"],
        "colliding_fraction": float(hit.mean()),
        "false_free": int((hit & ~collides).sum()),
        "false_alarms": int((collides & ~hit).sum()),
        "urdf": None if urdf_robot is None else urdf_peers(urdf_robot, states=states,
                                                            threads=threads, seed=seed,
                                                            motions=motions),
    })  # fmt: skip


def urdf_peers(robot: Robot, *, states: int, threads: int, seed: int, motions: int) -> dict:
    """A URDF robot against Drake's `SceneGraphCollisionChecker` (configurations and
    edges, parallel; `drake_peer`) and Pinocchio's `computeCollisionsInParallel`, both
    on the URDF's original geometry, the same states and the same link pairs; Drake's
    row says why when Drake is not installed.

    Edges are `bench motions`' (free starts, an RRTConnect step away), checked by Drake
    at `OMPL_RESOLUTION` of the joint box (its `edge_step_size`) and by `check_motions`
    (certified)."""
    from ..checking.motions import OMPL_RESOLUTION, check_motions, joint_box_extent
    from ..judges import PinocchioReference
    from .motions import planner_motions

    q = np.random.default_rng(seed).uniform(*robot.sample_range, (states, robot.n_joints))
    q32 = q.astype(np.float32)
    ours = np.asarray(verdicts.exact_collides(robot, q32))
    rate = states / best_of(lambda: verdicts.exact_collides(robot, q32), REPEATS)
    original = PinocchioReference(robot, geometry="original")
    configs = original.configurations(q)
    pin = states / best_of(lambda: original.collisions_parallel(configs, threads), REPEATS)
    out = {"robot": robot.name, "states": states, "dlgjk_collides_per_s": rate,
           "pinocchio_parallel_per_s": pin, "ratio_pinocchio": rate / pin}  # fmt: skip
    q0, q1 = planner_motions(robot, motions, seed)
    check_motions(robot, q0, q1)  # compiles
    t_ours, _ = _best(lambda: check_motions(robot, q0, q1))
    out |= {"motions": motions, "dlgjk_motions_per_s": motions / t_ours}
    try:
        from .drake_peer import DrakeChecker

        drake = DrakeChecker(robot, OMPL_RESOLUTION * joint_box_extent(robot))
    except ImportError:
        return out | {"drake_unavailable": "Drake is not installed: pip install drake"}
    free = drake.configs_free(q)
    t_drake, _ = _best(lambda: drake.configs_free(q))
    t_edges, _ = _best(lambda: drake.edges_free(q0, q1))
    return out | {
        "drake_unavailable": None,
        "drake_configs_per_s": states / t_drake, "ratio_drake": rate * t_drake / states,
        "drake_edges_per_s": motions / t_edges, "ratio_drake_edges": t_edges / t_ours,
        "drake_colliding_called_free": int((~free & ~ours).sum()),
        "drake_free_called_colliding": int((free & ours).sum()),
    }  # fmt: skip


def _best(fn):
    """(best seconds of `REPEATS` runs, the last run's result)."""
    best, out = np.inf, None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _mujoco_loop(mujoco, model, qpos: np.ndarray) -> np.ndarray:
    """(B,) bool: MuJoCo's contacts at dist <= 0, state by state, one `MjData`."""
    data = mujoco.MjData(model)
    out = np.zeros(len(qpos), bool)
    for b, row in enumerate(qpos):
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        out[b] = bool((data.contact.dist[: data.ncon] <= 0).any())
    return out


def _mujoco_pool(mujoco, model, qpos: np.ndarray, threads: int) -> np.ndarray:
    """`_mujoco_loop` split into `threads` chunks on a thread pool."""
    chunks = np.array_split(qpos, threads)
    with concurrent.futures.ThreadPoolExecutor(threads) as pool:
        parts = list(pool.map(lambda c: _mujoco_loop(mujoco, model, c), chunks))
    return np.concatenate(parts)


def _mjx(model, qpos: np.ndarray) -> dict:
    """MJX's rate on the batch (jit of vmap), its first call, or why it cannot run."""
    none = {"mjx_per_s": None, "mjx_first_call_s": None}
    try:
        import jax

        with contextlib.redirect_stdout(io.StringIO()):  # MJX prints which backends it lacks
            from mujoco import mjx
    except ImportError:
        return {**none, "mjx_unsupported": "mujoco-mjx is not installed"}
    try:
        mx = mjx.put_model(model)
    except NotImplementedError as err:
        return {**none, "mjx_unsupported": str(err).strip().splitlines()[0]}
    dx = mjx.make_data(mx)

    def contact_dist(row):
        d = mjx.collision(mx, mjx.kinematics(mx, dx.replace(qpos=row)))
        return (d._impl.contact.dist if hasattr(d, "_impl") else d.contact.dist).min()

    fn = jax.jit(jax.vmap(contact_dist))
    batch = jax.numpy.asarray(qpos, jax.numpy.float32)
    t0 = time.perf_counter()
    try:
        jax.block_until_ready(fn(batch))
    except Exception as err:  # noqa: BLE001  (XLA's errors: out of memory, say)
        first_line = str(err).strip().splitlines()[0][:160]
        return {**none, "mjx_unsupported": f"failed on {len(qpos)} states: {first_line}"}
    first = time.perf_counter() - t0
    t = best_of(lambda: fn(batch), REPEATS)
    return {"mjx_per_s": len(qpos) / t, "mjx_first_call_s": first, "mjx_unsupported": None}


def _text(res: dict) -> str:
    rows = [
        ("collider pairs checked (ours / MuJoCo's)", f"{res['collider_pairs']} / "
                                                     f"{res['mujoco_pairs']}"),
        ("dlgjk exact_collides states/s", f"{res['dlgjk_collides_per_s']:,.0f}"),
        ("dlgjk exact_check states/s", f"{res['dlgjk_check_per_s']:,.0f}"),
        ("MuJoCo C mj_kinematics + mj_collision states/s, 1 thread",
         f"{res['mujoco_per_s']:,.0f}"),
        (f"MuJoCo C, {res['threads']} threads", f"{res['mujoco_threads_per_s']:,.0f}"),
        ("ratio exact_collides / MuJoCo C, 1 thread", f"{res['ratio_mujoco']:.2f}x"),
        (f"ratio exact_collides / MuJoCo C, {res['threads']} threads",
         f"{res['ratio_mujoco_threads']:.2f}x"),
    ]  # fmt: skip
    if res["mjx_per_s"] is None:
        rows.append(("MJX (jit, vmap, CPU)", f"not run: {res['mjx_unsupported']}"))
    else:
        rows += [
            (
                f"MJX (jit, vmap, CPU) states/s, batch of {res['mjx_states']}",
                f"{res['mjx_per_s']:,.3g}",
            ),
            ("MJX first call (compilation) s", f"{res['mjx_first_call_s']:.1f}"),
            ("ratio exact_collides / MJX", f"{res['ratio_mjx']:,.0f}x"),
        ]
    rows += [
        ("states MuJoCo finds colliding", f"{res['colliding_fraction']:.1%}"),
        ("of them called free by dlgjk (must be 0)", f"{res['false_free']}"),
        ("false alarms (colliding for dlgjk, free for MuJoCo)", f"{res['false_alarms']}"),
    ]
    if res["urdf"] is not None:
        rows += _urdf_rows(res["urdf"], res["threads"])
    width = max(len(k) for k, _ in rows)
    head = (f"dlgjk bench peers -- {res['robot']}, {res['states']:,} uniform states, "
            f"{res['machine']}")  # fmt: skip
    return "\n".join([head] + [f"  {k:<{width}}  {v}" for k, v in rows])


def _urdf_rows(u: dict, threads: int) -> list[tuple[str, str]]:
    rows = [
        (f"{u['robot']} (URDF): dlgjk exact_collides states/s",
         f"{u['dlgjk_collides_per_s']:,.0f}"),
        (f"  Pinocchio computeCollisionsInParallel, original geometry, {threads} threads",
         f"{u['pinocchio_parallel_per_s']:,.0f}"),
        ("  ratio exact_collides / Pinocchio", f"{u['ratio_pinocchio']:.2f}x"),
        (f"  dlgjk check_motions motions/s ({u['motions']} motions)",
         f"{u['dlgjk_motions_per_s']:,.0f}"),
    ]  # fmt: skip
    if u.get("drake_unavailable"):
        return rows + [("  Drake SceneGraphCollisionChecker", u["drake_unavailable"])]
    return rows + [
        ("  Drake CheckConfigsCollisionFree states/s (parallel)",
         f"{u['drake_configs_per_s']:,.0f}"),
        ("  ratio exact_collides / Drake", f"{u['ratio_drake']:.2f}x"),
        ("  Drake CheckEdgesCollisionFree motions/s", f"{u['drake_edges_per_s']:,.0f}"),
        ("  ratio check_motions / Drake edges", f"{u['ratio_drake_edges']:.2f}x"),
        ("  states Drake finds colliding that dlgjk calls free (must be 0)",
         f"{u['drake_colliding_called_free']}"),
        ("  states dlgjk calls colliding that Drake calls free",
         f"{u['drake_free_called_colliding']}"),
    ]  # fmt: skip
