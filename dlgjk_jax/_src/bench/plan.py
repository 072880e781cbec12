"""`dlgjk bench plan`: OMPL planning with the package's checkers against a reference.

For each robot, `problems` start/goal pairs are drawn (NumPy seed 0): both states
free according to our exact check AND the reference (`judges.reference_checker`), and their
straight joint-space motion colliding according to the reference over at least
`BLOCKED_FRACTION` of its length, so the planner has real work. Each problem is
planned with the same OMPL planner and the same seeds by:

- `dlgjk`: exact GJK per state, certified motions (`planning.checkers`);
- `discrete-reference`: the reference per state, OMPL's DiscreteMotionValidator.

OMPL takes one seed per process, so each (robot, checker, seed) runs in its own
process (spawned; its startup and compilation are not timed): the two checkers meet
the same random sequence at the start of every seed's run.

The paths are then judged: ours by `check_path(segments=True)` and the reference at
dense samples; the reference's by `check_path(segments=True)` on our geometry, and
each motion we cannot certify is sampled densely by the reference itself, so a
"discrete checking accepted a colliding motion" is backed by the independent judge.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import pathlib
import pickle
import platform
import subprocess
import sys
import tempfile
from typing import Any

import numpy as np

from ..checking.motions import motion_samples
from ..checking.paths import check_path
from ..compilation_cache import enable_compilation_cache
from ..planning.problems import swap_problems
from ..robots.io import load_robot
from ..robots.types import Robot
from .result import BenchResult

JUDGE_STEP = 1e-3
"""Dense samples of an uncertified motion: max joint change (rad or m) between samples."""
PATH_STEP = 5e-3
"""Dense samples along our own paths, judged by the reference (rad or m)."""


def _first_collision(reference, states: np.ndarray) -> int | None:
    for i, q in enumerate(states):
        if reference.collides(q):
            return i
    return None


def _worker(spec: dict, checker: str, seed: int, problems, planner: str, time_limit: float):
    """One process: seed OMPL, plan every problem with `checker`; returns result dicts."""
    from ..judges import reference_checker
    from ..planning import StateChecker, plan, seed_ompl

    if spec.get("compilation_cache", True):
        enable_compilation_cache()
    robot = load_robot(spec["robot"], **spec["options"])
    seed_ompl(seed)
    shared: dict[str, Any]
    if checker == "dlgjk":
        shared = {"states": StateChecker(robot)}
        _warm_up(robot, shared["states"])
    else:
        shared = {"reference": reference_checker(robot, spec["options"].get("package_dirs"))}
    out = []
    for start, goal in problems:
        res = plan(
            robot,
            start,
            goal,
            planner=planner,
            time_limit=time_limit,
            checker=checker,
            joints=spec.get("joints"),
            **shared,
        )
        out.append(res._asdict())
    return out


def _judge_ours(robot, reference, path) -> dict:
    cp = check_path(robot, path, segments=True, on_invalid="collision")
    hits = sum(
        _first_collision(reference, motion_samples(path[i], path[i + 1], PATH_STEP)) is not None
        for i in range(len(path) - 1)
    )
    assert cp.segment_certified is not None  # segment mode
    return {"uncertified": int((~cp.segment_certified).sum()), "reference_colliding": hits}


def _judge_reference(robot, reference, path) -> dict:
    """Our verdicts on a path the reference planner accepted, and the reference's own
    dense verdict inside every interval we could not certify."""
    cp = check_path(robot, path, segments=True, on_invalid="collision")
    confirmed = {
        i
        for i, t0, t1 in cp.uncertified
        if _first_collision(reference, motion_samples(path[i], path[i + 1], JUDGE_STEP, t0, t1))
        is not None
    }
    assert cp.segment_certified is not None  # segment mode
    return {
        "segments": len(path) - 1,
        "states_ours_colliding": int(cp.collision.sum()),
        "uncertified": int((~cp.segment_certified).sum()),
        "reference_colliding": len(confirmed),
    }


def _warm_up(robot: Robot, states) -> None:
    """Compile the certificate's exact_check sizes before any timed plan."""
    from ..planning import MotionChecker

    motions = MotionChecker(robot, states, screen=0)
    rng = np.random.default_rng(1)
    for _ in range(3):
        motions.free(*rng.uniform(*robot.sample_range, (2, robot.n_joints)))


def arm_joints(robot: Robot) -> list[int] | None:
    """The joints planned for `robot` in `bench plan`: Baxter's 14 arm joints (its two
    gripper fingers held), all joints of any other robot (None)."""
    if robot.name != "baxter":
        return None
    return [i for i, n in enumerate(robot.joint_names) if n.startswith(("left_", "right_"))]


def _run_process(spec, checker, seed, problems, planner, time_limit) -> list:
    """`_worker` in a fresh Python process (`python -m dlgjk_jax._src.bench.plan JOB
    RESULT`, pickles in a temporary folder): OMPL's seed is per process."""
    with tempfile.TemporaryDirectory() as tmp:
        job, result = pathlib.Path(tmp, "job.pkl"), pathlib.Path(tmp, "result.pkl")
        job.write_bytes(pickle.dumps((spec, checker, seed, problems, planner, time_limit)))
        run = subprocess.run(
            [sys.executable, "-m", __name__, str(job), str(result)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        if run.returncode:
            last = (run.stderr.strip().splitlines() or ["no output"])[-1]
            raise RuntimeError(f"bench plan worker ({checker}, seed {seed}) failed: {last}")
        return pickle.loads(result.read_bytes())


def _median(xs) -> float | None:
    return float(np.median(xs)) if len(xs) else None


@dataclasses.dataclass(frozen=True)
class PlanResult(BenchResult):
    """`bench_plan`'s figures: the planner, problems, seeds and time limit, the machine,
    and per robot and checker the runs, solutions, median time (s), state and motion
    checks, and the reference's judgement of every path."""

    planner: str
    problems: int
    seeds: int
    time_limit_s: float
    machine: str
    robots: list[Any]

    def text(self) -> str:
        return _text(self.to_json())


def bench_plan(
    specs: list[dict],
    *,
    problems: int = 5,
    seeds: int = 3,
    planner: str = "RRTConnect",
    time_limit: float = 30.0,
) -> PlanResult:
    """Plan `problems` x `seeds` per robot with both checkers and judge the paths.

    Args:
      specs: robots, each `{"robot": name or path, "options": load_robot options}`,
        optionally `"joints"`: the planned joints' indices (default all).
      problems: start/goal pairs per robot (`swap_problems`).
      seeds: OMPL seeds 1..seeds, one process per (robot, checker, seed).
      planner: an `ompl.geometric` planner.
      time_limit: seconds per plan.

    Returns:
      figures per robot (`robots`), JSON-ready.
    """
    from ..judges import reference_checker
    from ..planning import StateChecker

    out = {"planner": planner, "problems": problems, "seeds": seeds, "time_limit_s": time_limit,
           "machine": f"{platform.processor() or platform.machine()}, "
           f"{multiprocessing.cpu_count()} CPUs", "robots": []}  # fmt: skip
    for spec in specs:
        robot = load_robot(spec["robot"], **spec["options"])
        spec = {"joints": arm_joints(robot), **spec}
        reference = reference_checker(robot, spec["options"].get("package_dirs"))
        states = StateChecker(robot)
        joints = spec.get("joints")
        pairs = swap_problems(robot, reference, states, problems, joints=joints)
        runs = {}
        for checker in ("dlgjk", "discrete-reference"):
            runs[checker] = [
                r
                for seed in range(1, seeds + 1)
                for r in _run_process(spec, checker, seed, pairs, planner, time_limit)
            ]
        ours = [_judge_ours(robot, reference, r["path"]) for r in runs["dlgjk"] if r["solved"]]
        theirs = [
            _judge_reference(robot, reference, r["path"])
            for r in runs["discrete-reference"]
            if r["solved"]
        ]
        row: dict[str, Any] = {
            "robot": robot.name,
            "joints": robot.n_joints if joints is None else len(joints),
            "reference": reference.name,
        }
        for checker, rs in runs.items():
            solved = [r for r in rs if r["solved"]]
            row[checker] = {
                "runs": len(rs),
                "solved": len(solved),
                "median_time_s": _median([r["time_s"] for r in solved]),
                "total_time_s": float(sum(r["time_s"] for r in rs)),
                "median_state_checks": _median([r["state_checks"] for r in solved]),
                "median_motion_checks": _median([r["motion_checks"] for r in solved]),
            }
        row["dlgjk"]["paths_uncertified"] = sum(j["uncertified"] > 0 for j in ours)
        row["dlgjk"]["paths_reference_colliding"] = sum(j["reference_colliding"] > 0 for j in ours)
        row["discrete-reference"].update(
            segments=sum(j["segments"] for j in theirs),
            paths_with_states_ours_colliding=sum(j["states_ours_colliding"] > 0 for j in theirs),
            paths_uncertified=sum(j["uncertified"] > 0 for j in theirs),
            segments_uncertified=sum(j["uncertified"] for j in theirs),
            paths_reference_colliding=sum(j["reference_colliding"] > 0 for j in theirs),
            segments_reference_colliding=sum(j["reference_colliding"] for j in theirs),
        )
        out["robots"].append(row)
    return PlanResult.from_figures(out)


def _text(res: dict) -> str:
    """The figures of `bench_plan` as a text table."""
    lines = [
        f"dlgjk bench plan -- {res['planner']}, {res['problems']} problems x {res['seeds']} "
        f"seeds per robot, {res['time_limit_s']:g} s limit; {res['machine']}",
    ]
    for row in res["robots"]:
        ours, ref = row["dlgjk"], row["discrete-reference"]
        lines += [
            "",
            f"{row['robot']} ({row['joints']} joints); reference: {row['reference']}",
            f"  {'checker':<34}{'solved':>9}{'median s':>10}{'states':>9}{'motions':>9}",
        ]
        for name, r in (("dlgjk (exact, certified motions)", ours),
                        ("reference + discrete motions", ref)):  # fmt: skip
            t = r["median_time_s"]
            lines.append(
                f"  {name:<34}{r['solved']:>4} / {r['runs']:<3}"
                f"{'-' if t is None else f'{t:.3f}':>10}"
                f"{r['median_state_checks'] or 0:>9.0f}{r['median_motion_checks'] or 0:>9.0f}"
            )
        lines += [
            f"  dlgjk paths: not certified {ours['paths_uncertified']}, "
            f"colliding for the reference {ours['paths_reference_colliding']} "
            f"(of {ours['solved']})",
            f"  reference paths ({ref['solved']}, {ref['segments']} motions): a state colliding "
            f"for our hulls in {ref['paths_with_states_ours_colliding']}; motions not "
            f"certified {ref['segments_uncertified']} (in {ref['paths_uncertified']} paths), "
            f"of which the reference itself finds colliding {ref['segments_reference_colliding']} "
            f"(in {ref['paths_reference_colliding']} paths)",
        ]
    return "\n".join(lines)


if __name__ == "__main__":  # a worker of _run_process: JOB and RESULT pickles
    _job = pickle.loads(pathlib.Path(sys.argv[1]).read_bytes())
    pathlib.Path(sys.argv[2]).write_bytes(pickle.dumps(_worker(*_job)))
