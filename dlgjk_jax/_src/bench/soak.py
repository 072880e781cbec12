"""`dlgjk bench guard --soak SECONDS`: the real-time gate under sustained 50 Hz load.

`soak_guard` sends `Guard.allow` one command every 20 ms (absolute release times
`start + k * period`, sleeping until each), for SECONDS after a warm-up, along a
smooth path through the robot's joint space: cubic (smoothstep) joint motions
between random waypoints inside the joint limits, each segment as slow as the
slowest joint needs to stay under its velocity limit (0.5 rad/s revolute, 0.2 m/s
prismatic). Uniform waypoints of `four_arm` collide often, so the path keeps
passing close to contact and into collision. The whole path is generated before
timing starts.

It reports, and bounds: missed deadlines (a command whose decision comes later
than its release plus one period, be it from its own latency or a late start;
bound 0), resident memory growth after the warm-up (VmRSS; bound < 10 MB),
latency percentiles overall and per tenth of the run, and the verdicts of a
sample of the commands against `exact_check` (the independent judge; bounds: no
command the guard let through that `exact_check` calls colliding, and no
disagreement at all, since `Guard` claims `exact_check`'s verdicts).
"""

from __future__ import annotations

import contextlib
import gc
import os
import time
from typing import NamedTuple

import numpy as np

from ..checking.exact import exact_check
from ..learning.guard import Guard
from ..robots.types import Robot
from .soak_path import PERIOD_S, soak_path
from .soak_report import RSS_BOUND_MB
from .soak_result import SoakResult

WINDOWS = 10
"""Latency windows: the run is reported per tenth."""


def _rss_bytes() -> int:
    """Resident set size of this process (bytes): VmRSS of /proc/self/status, else the
    peak from `resource` (non-Linux)."""
    try:
        with open("/proc/self/status", "rb") as f:
            for line in f:
                if line.startswith(b"VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def scheduling() -> str:
    """This process's CPU scheduling, e.g. `"SCHED_FIFO priority 50"` or
    `"SCHED_OTHER nice 0"`."""
    try:
        policy = os.sched_getscheduler(0)
    except (AttributeError, OSError):
        return "unknown"
    names = {getattr(os, k): k for k in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH")}
    name = names.get(policy, str(policy))
    if policy in (getattr(os, "SCHED_FIFO", -1), getattr(os, "SCHED_RR", -1)):
        return f"{name} priority {os.sched_getparam(0).sched_priority}"
    return f"{name} nice {os.getpriority(os.PRIO_PROCESS, 0)}"


@contextlib.contextmanager
def realtime(priority: int | None):
    """Run the block with every thread of this process (the caller's and JAX's
    runtime threads) under SCHED_FIFO at `priority` (1-99; root or CAP_SYS_NICE),
    then restore each thread's policy; None: leave the scheduling as it is.

    Raises:
      OSError: the system refuses real-time scheduling (one line, naming the option).
    """
    if priority is None:
        yield
        return
    if not 1 <= priority <= 99:
        raise ValueError(f"--rt-priority {priority}: SCHED_FIFO priorities are 1 to 99")
    if not hasattr(os, "SCHED_FIFO"):
        raise OSError("--rt-priority: this system has no SCHED_FIFO")
    saved = {}
    try:
        for tid in map(int, os.listdir("/proc/self/task")):
            try:
                saved[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid))
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:  # the thread ended meanwhile
                saved.pop(tid, None)
            except PermissionError as err:
                raise OSError(
                    f"--rt-priority {priority}: SCHED_FIFO refused ({err.strerror}; needs root "
                    "or CAP_SYS_NICE)"
                ) from None
        yield
    finally:
        for tid, (policy, param) in saved.items():
            try:
                os.sched_setscheduler(tid, policy, param)
            except OSError:
                pass


class _GcTimer:
    """Counts the garbage collector's passes and their time while installed."""

    def __init__(self):
        self.passes, self.seconds, self.longest, self._t = 0, 0.0, 0.0, 0.0

    def __call__(self, phase, _info):
        if phase == "start":
            self._t = time.perf_counter()
        else:
            dt = time.perf_counter() - self._t
            self.passes, self.seconds, self.longest = (
                self.passes + 1,
                self.seconds + dt,
                max(self.longest, dt),
            )


def _steal_ticks() -> int:
    """Host steal time of this machine so far, all CPUs (clock ticks, `/proc/stat`): time
    a virtual CPU wanted to run and the hypervisor ran something else; 0 where unknown."""
    try:
        with open("/proc/stat", "rb") as f:
            return int(f.readline().split()[8])
    except (OSError, IndexError, ValueError):
        return 0


def _thread_usage() -> tuple[int, int, int]:
    """(involuntary context switches, minor page faults, major page faults) of the
    calling thread so far (zeros where the system cannot tell)."""
    import resource

    try:
        r = resource.getrusage(resource.RUSAGE_THREAD)
    except (AttributeError, OSError):
        return 0, 0, 0
    return r.ru_nivcsw, r.ru_minflt, r.ru_majflt


class _Record:
    """Preallocated per-command arrays of one loop (nothing grows while it runs)."""

    def __init__(self, n: int, rss_every: int = 0):
        self.latency = np.zeros(n)  # s
        self.late = np.zeros(n)  # s, start minus release
        self.allowed = np.zeros(n, bool)
        self.steal = np.zeros(n + 1, np.int64)  # cumulative ticks; [0] before the loop
        self.usage = np.zeros((n + 1, 3), np.int64)  # cumulative, `_thread_usage`
        self.rss_every = rss_every
        self.rss = np.zeros((n - 1) // rss_every + 1 if rss_every and n else 0, np.int64)


THREAD_VARIABLES = ("XLA_FLAGS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
"""Environment variables that set the threads XLA and NumPy hand work to (reported)."""
WAITS = ("sleep", "spin", "warm")
"""How the loop waits for the next release: `sleep` (the OS wakes it; the CPU may idle,
and a virtual machine's host may wake it late), `spin` (busy-waits the slack on its
core, as a real-time loop on a reserved core does; one core at 100 %) or `warm`
(sleeps until `WARM_AHEAD_S` before the release, sends the previous command again,
whose verdict it drops, to bring the guard's tables and code back into the caches,
then busy-waits to the release: about a tenth of a core at 50 Hz)."""
WARM_AHEAD_S = 0.002
"""How long before each release the `warm` wait wakes (s)."""


def _run(allow, q, period, t0, rec: _Record, wait: str = "sleep") -> None:
    """Send `q[k]` at `t0 + k * period` (absolute; sleep or spin until then, `WAITS`),
    recording into `rec`: latency, lateness of the start, verdict, and after each
    decision (in the slack, outside the timed call) host steal and this thread's
    context switches and page faults; every `rec.rss_every` commands the RSS."""
    perf, sleep, every = time.perf_counter, time.sleep, rec.rss_every
    spin, warm = wait == "spin", wait == "warm"
    early = WARM_AHEAD_S if warm else 0.0
    rec.steal[0], rec.usage[0] = _steal_ticks(), _thread_usage()
    for k in range(len(q)):
        release = t0 + k * period
        slack = release - early - perf()
        if not spin and slack > 0:
            sleep(slack)
        if warm and k and slack > 0:  # woken early (not already late): warm the caches
            allow(q[k - 1])  # the previous command, never this one: its verdict is dropped
        if spin or warm:
            while perf() < release:
                pass
        start = perf()
        rec.allowed[k] = allow(q[k])
        end = perf()
        rec.latency[k] = end - start
        rec.late[k] = start - release
        rec.steal[k + 1], rec.usage[k + 1] = _steal_ticks(), _thread_usage()
        if every and k % every == 0:
            rec.rss[k // every] = _rss_bytes()


def _percentiles_us(lat: np.ndarray) -> dict:
    if len(lat) == 0:
        return {"p50_us": 0.0, "p99_us": 0.0, "p999_us": 0.0, "max_us": 0.0}
    p = np.percentile(lat, [50, 99, 99.9]) * 1e6
    return {
        "p50_us": float(p[0]),
        "p99_us": float(p[1]),
        "p999_us": float(p[2]),
        "max_us": float(lat.max() * 1e6),
    }


def soak_guard(
    robot: Robot,
    seconds: float,
    *,
    warmup_s: float = 5.0,
    verdict_every: int = 50,
    period_s: float = PERIOD_S,
    seed: int = 0,
    guard=None,
    freeze_gc: bool = True,
    rt_priority: int | None = None,
    wait: str = "sleep",
) -> SoakResult:
    """Run the soak; returns its `SoakResult` (the figures, and the per-command arrays
    of the measured run under `series`).

    Args:
      robot: a robot with shipped certified models (`Guard.pretrained`).
      seconds: length of the measured run (s), after `warmup_s` of the same load.
      warmup_s: seconds of 50 Hz commands before measuring (the RSS baseline is taken
        at its end).
      verdict_every: every this many commands (of the measured run) is checked
        against `exact_check`, in one batch after the loop.
      period_s: the control period (s).
      seed: path seed.
      guard: a `Guard` to soak (default `Guard.pretrained(robot)`).
      freeze_gc: `gc.freeze()` after the warm-up (what is alive then is never
        scanned again), so collections during the run only scan new objects.
      rt_priority: SCHED_FIFO priority of all the process's threads during the
        warm-up and the run (`realtime`); None: the scheduling it was started with.
      wait: `"sleep"`, `"spin"` or `"warm"` between commands (`WAITS`).
    """

    n_warm = int(round(warmup_s / period_s))
    n = int(round(seconds / period_s))
    _check_options(n, seconds, period_s, wait, rt_priority)
    guard = Guard.pretrained(robot) if guard is None else guard
    q = soak_path(robot, (n_warm + n) * period_s, seed=seed, rate_hz=1 / period_s)
    run = _measure(guard.allow, q[:n_warm], q[n_warm:], period_s, wait, rt_priority, freeze_gc)
    q = q[n_warm:]
    # after the loop: which commands took the exact fallback, and the judge's verdicts
    risky = np.array([guard.at_risk(x).any() for x in q]) if n else np.zeros(0, bool)
    idx = np.arange(0, n, verdict_every)
    judge = exact_check(robot, q[idx]) if n else None
    out = {
        "robot": robot.name,
        "seconds": seconds,
        "warmup_s": warmup_s,
        "period_ms": period_s * 1e3,
        "rate_hz": 1 / period_s,
        "scheduling": run.policy,
        "gc_frozen": freeze_gc,
        "wait": wait,
        "environment": {k: os.environ.get(k, "") for k in THREAD_VARIABLES},
        **_timing_figures(run, risky, period_s),
        **_verdict_figures(run.rec.allowed, idx, judge, verdict_every),
    }
    out["bounds"] = _bounds(out)
    out["passed"] = all(b["pass"] for b in out["bounds"].values())
    series = {
        "commands": q,
        "allowed": run.rec.allowed,
        "latency_s": run.rec.latency,
        "late_s": run.rec.late,
        "exact_fallback": risky,
        "rss_bytes": run.rec.rss,
        "rss_every": run.rec.rss_every,
    }
    return SoakResult.from_figures({**out, "series": series})


def _check_options(n: int, seconds: float, period_s: float, wait: str, rt_priority) -> None:
    """Refuse, in one line, a soak shorter than a period, an unknown wait or a FIFO
    priority outside 1-99."""
    if n < 1:
        raise ValueError(f"--soak {seconds:g}: shorter than one {period_s * 1e3:g} ms period")
    if wait not in WAITS:
        raise ValueError(f"--wait {wait!r}: use one of {WAITS}")
    if rt_priority is not None and not 1 <= rt_priority <= 99:
        raise ValueError(f"--rt-priority {rt_priority}: SCHED_FIFO priorities are 1 to 99")


class _Run(NamedTuple):
    """What the measured loop recorded, and around it."""

    rec: _Record
    wall: float  # s, from the first release to the last decision
    rss_start: int  # bytes, after the warm-up
    rss_end: int
    policy: str  # `scheduling()` during the run
    timer: _GcTimer


def _measure(allow, warm, q, period_s, wait, rt_priority, freeze_gc) -> _Run:
    """The warm-up (`warm`, (n_warm, n_joints)) and the measured loop over `q`, under
    `realtime(rt_priority)`, with the garbage collector frozen after the warm-up when
    `freeze_gc` and timed throughout."""
    rec, warm_rec = _Record(len(q), max(1, int(round(1.0 / period_s)))), _Record(len(warm))
    allow(warm[0] if len(warm) else q[0])
    timer = _GcTimer()
    with realtime(rt_priority):
        _run(allow, warm, period_s, time.perf_counter() + period_s, warm_rec, wait)
        gc.collect()
        if freeze_gc:
            gc.freeze()
        gc.callbacks.append(timer)
        try:
            policy = scheduling()
            rss_start = _rss_bytes()
            t0 = time.perf_counter() + period_s
            _run(allow, q, period_s, t0, rec, wait)
            wall = time.perf_counter() - t0
            rss_end = _rss_bytes()
        finally:
            gc.callbacks.remove(timer)
            if freeze_gc:
                gc.unfreeze()
    return _Run(rec, wall, rss_start, rss_end, policy, timer)


def _timing_figures(run: _Run, risky: np.ndarray, period_s: float) -> dict:
    """Deadlines, latencies (overall, per tenth of the run, by path), memory, host steal,
    context switches, page faults and collector passes of the measured loop."""
    rec, n = run.rec, len(run.rec.latency)
    lat, late = rec.latency, rec.late
    missed = late + lat > period_s
    steal = np.diff(rec.steal)  # ticks since the previous decision
    usage = np.diff(rec.usage, axis=0)
    tick = 1 / os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 0.01
    rss_mb = rec.rss / 1e6
    return {
        "commands_sent": int(n),
        "wall_s": run.wall,
        "achieved_hz": n / run.wall if run.wall > 0 else 0.0,
        "missed_deadlines": int(missed.sum()),
        "late_starts": int((late > period_s).sum()),
        "start_lateness_us": {
            "p50_us": float(np.percentile(late, 50) * 1e6) if n else 0.0,
            "p99_us": float(np.percentile(late, 99) * 1e6) if n else 0.0,
            "max_us": float(late.max() * 1e6) if n else 0.0,
        },
        "latency": _percentiles_us(lat),
        "latency_first_level_only": _percentiles_us(lat[~risky]),
        "latency_exact_fallback": _percentiles_us(lat[risky]),
        "exact_fallback_fraction": float(risky.mean()) if n else 0.0,
        "allowed_fraction": float(rec.allowed.mean()) if n else 0.0,
        "windows": _windows(rec, missed, period_s),
        "rss_start_mb": run.rss_start / 1e6,
        "rss_end_mb": run.rss_end / 1e6,
        "rss_growth_mb": (run.rss_end - run.rss_start) / 1e6,
        "rss_max_growth_mb": float(rss_mb.max() - run.rss_start / 1e6) if n else 0.0,
        "host_steal_s": float((rec.steal[-1] - rec.steal[0]) * tick),
        "involuntary_switches": int(usage[:, 0].sum()),
        "minor_page_faults": int(usage[:, 1].sum()),
        "major_page_faults": int(usage[:, 2].sum()),
        "missed_with_host_steal": int(np.sum(missed & (steal > 0))),
        "missed_late_start": int(np.sum(missed & (late > lat))),
        "missed_long_call": int(np.sum(missed & (late <= lat))),
        "misses": _misses(rec, missed, risky, steal, usage, period_s),
        "gc_passes": run.timer.passes,
        "gc_seconds": run.timer.seconds,
        "gc_longest_us": run.timer.longest * 1e6,
    }


def _windows(rec: _Record, missed: np.ndarray, period_s: float) -> list[dict]:
    """Commands, misses, latency percentiles and RSS per tenth of the run (`WINDOWS`)."""
    edges = np.linspace(0, len(rec.latency), WINDOWS + 1).astype(int)
    return [
        {
            "from_s": a * period_s,
            "to_s": b * period_s,
            "commands": int(b - a),
            "missed": int(missed[a:b].sum()),
            **_percentiles_us(rec.latency[a:b]),
            "rss_mb": float(rec.rss[max(b - 1, 0) // rec.rss_every] / 1e6),
        }
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    ]


def _misses(rec: _Record, missed, risky, steal, usage, period_s: float) -> list[dict]:
    """The first 100 missed deadlines, each with what the system did around it."""
    return [
        {
            "t_s": float(k * period_s),
            "latency_us": float(rec.latency[k] * 1e6),
            "late_us": float(rec.late[k] * 1e6),
            "exact_fallback": bool(risky[k]),
            "host_steal_ticks": int(steal[k]),
            "involuntary_switches": int(usage[k, 0]),
            "page_faults": int(usage[k, 1] + usage[k, 2]),
        }
        for k in np.flatnonzero(missed)[:100]
    ]


def _verdict_figures(allowed: np.ndarray, idx: np.ndarray, judge, every: int) -> dict:
    """The guard's verdicts on the sampled commands `idx` against `exact_check`'s."""
    truth = judge.collision if judge is not None else np.zeros(0, bool)
    near = int(np.sum(~truth & (judge.distance < 0.005))) if judge is not None else 0
    return {
        "verdict_every": every,
        "verdicts_checked": int(len(idx)),
        "verdicts_colliding": int(truth.sum()),
        "verdicts_near_contact": near,
        "verdict_mismatches": int(np.sum(allowed[idx] == truth)),  # allowed == collides
        "false_free": int(np.sum(allowed[idx] & truth)),
        "false_alarms": int(np.sum(~allowed[idx] & ~truth)),
    }


def _bounds(out: dict) -> dict:
    """The soak's bounds, each with its value, its text and whether it passed."""
    bounds = {
        "missed_deadlines": {"value": out["missed_deadlines"], "bound": "== 0"},
        "rss_growth_mb": {"value": out["rss_growth_mb"], "bound": f"< {RSS_BOUND_MB:g}"},
        "false_free": {"value": out["false_free"], "bound": "== 0"},
        "verdict_mismatches": {"value": out["verdict_mismatches"], "bound": "== 0"},
    }
    for name, b in bounds.items():
        b["pass"] = bool(b["value"] < RSS_BOUND_MB if name == "rss_growth_mb" else b["value"] == 0)
    return bounds
