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

import numpy as np

from ..checking.exact import exact_check
from ..robots.types import Robot

PERIOD_S = 0.02
"""The control period of the paper's 50 Hz mode (s)."""
REVOLUTE_SPEED = 0.5
"""Velocity limit of a revolute joint along the soak path (rad/s)."""
PRISMATIC_SPEED = 0.2
"""Velocity limit of a prismatic joint along the soak path (m/s)."""
RSS_BOUND_MB = 10.0
"""Bound on resident memory growth after the warm-up (MB, 10^6 bytes)."""
WINDOWS = 10
"""Latency windows: the run is reported per tenth."""


def soak_path(
    robot: Robot,
    seconds: float,
    *,
    seed: int = 0,
    rate_hz: float = 1 / PERIOD_S,
    colliding_share: float = 0.25,
) -> np.ndarray:
    """Commands along a smooth random path, sampled at `rate_hz`.

    Waypoints are uniform inside the joint limits (`robot.sample_range`), a share
    `colliding_share` of them drawn among colliding states and the rest among free
    ones (`exact_check` sorts the candidates), so the path moves mostly through free
    space, passes close to contact and now and then into collision. Between two
    waypoints every joint follows the cubic `3 s^2 - 2 s^3` (zero velocity at both
    ends, peak velocity 1.5 x mean); the segment lasts as long as the joint that moves
    furthest relative to its velocity limit needs (`REVOLUTE_SPEED`,
    `PRISMATIC_SPEED`), at least 0.2 s. Continuous joints move within [-pi, pi].

    Args:
      robot: the robot.
      seconds: length of the path (s).
      seed: waypoint seed.
      rate_hz: commands per second.
      colliding_share: probability that a waypoint collides (0: all free).

    Returns:
      (n, n_joints) float32 commands, SI units, n = round(seconds * rate_hz); every
      command within the float32 limits.
    """
    rng = np.random.default_rng(seed)
    lower, upper = robot.sample_range
    speed = np.where(robot.is_prismatic, PRISMATIC_SPEED, REVOLUTE_SPEED)
    n = int(round(seconds * rate_hz))
    if n == 0:
        return np.zeros((0, robot.n_joints), np.float32)
    pools = {True: [], False: []}

    def waypoint() -> np.ndarray:
        kind = bool(rng.random() < colliding_share)
        while not pools[kind]:  # 1024 candidates at a time, sorted by the exact checker
            cand = rng.uniform(lower, upper, (1024, robot.n_joints)).astype(np.float32)
            hit = exact_check(robot, cand).collision
            for c, h in zip(cand.astype(np.float64), hit, strict=True):
                pools[bool(h)].append(c)
        return pools[kind].pop()

    t = np.arange(n) / rate_hz
    knots, points = [0.0], [waypoint()]
    while knots[-1] <= t[-1]:
        nxt = waypoint()
        knots.append(knots[-1] + max(0.2, float(np.max(1.5 * np.abs(nxt - points[-1]) / speed))))
        points.append(nxt)
    knots, points = np.array(knots), np.array(points)
    seg = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
    s = ((t - knots[seg]) / (knots[seg + 1] - knots[seg]))[:, None]
    q = points[seg] + (points[seg + 1] - points[seg]) * (3 * s**2 - 2 * s**3)
    # float32 rounding must not push a command past a limit: keep it in float32 limits
    lo32 = np.nextafter(lower.astype(np.float32), np.float32(np.inf))
    hi32 = np.nextafter(upper.astype(np.float32), np.float32(-np.inf))
    return np.clip(q.astype(np.float32), lo32, hi32)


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
        if not spin and release - perf() > early:
            sleep(release - early - perf())
        if warm and k:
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
) -> dict:
    """Run the soak; returns a dict of figures and, under `"series"`, the per-command
    arrays of the measured run (`commands` (n, n_joints) float32, `allowed` (n,) bool,
    `latency_s` and `late_s` (n,) s, `exact_fallback` (n,) bool, `rss_bytes` once a
    second) for `plot_soak` and for tests.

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
    from ..learning.guard import Guard

    n_warm = int(round(warmup_s / period_s))
    n = int(round(seconds / period_s))
    if n < 1:
        raise ValueError(f"--soak {seconds:g}: shorter than one {period_s * 1e3:g} ms period")
    if wait not in WAITS:
        raise ValueError(f"--wait {wait!r}: use one of {WAITS}")
    if rt_priority is not None and not 1 <= rt_priority <= 99:
        raise ValueError(f"--rt-priority {rt_priority}: SCHED_FIFO priorities are 1 to 99")
    guard = Guard.pretrained(robot) if guard is None else guard
    q = soak_path(robot, (n_warm + n) * period_s, seed=seed, rate_hz=1 / period_s)
    warm, q = q[:n_warm], q[n_warm:]
    rss_every = max(1, int(round(1.0 / period_s)))  # once a second
    rec, warm_rec = _Record(n, rss_every), _Record(n_warm)
    allow = guard.allow
    allow(warm[0] if n_warm else q[0])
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
    lat, late, verdict, rss = rec.latency, rec.late, rec.allowed, rec.rss
    missed = late + lat > period_s
    steal = np.diff(rec.steal)  # ticks since the previous decision
    usage = np.diff(rec.usage, axis=0)
    tick = 1 / os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 0.01
    # after the loop: which commands took the exact fallback, and the judge's verdicts
    risky = np.array([guard.at_risk(x).any() for x in q]) if n else np.zeros(0, bool)
    idx = np.arange(0, n, verdict_every)
    judge = exact_check(robot, q[idx]) if n else None
    truth = judge.collision if judge is not None else np.zeros(0, bool)
    windows = []
    edges = np.linspace(0, n, WINDOWS + 1).astype(int)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        windows.append(
            {
                "from_s": a * period_s,
                "to_s": b * period_s,
                "commands": int(b - a),
                "missed": int(missed[a:b].sum()),
                **_percentiles_us(lat[a:b]),
                "rss_mb": float(rss[max(b - 1, 0) // rss_every] / 1e6),
            }
        )
    rss_mb = rss / 1e6
    misses = [
        {
            "t_s": float(k * period_s),
            "latency_us": float(lat[k] * 1e6),
            "late_us": float(late[k] * 1e6),
            "exact_fallback": bool(risky[k]),
            "host_steal_ticks": int(steal[k]),
            "involuntary_switches": int(usage[k, 0]),
            "page_faults": int(usage[k, 1] + usage[k, 2]),
        }
        for k in np.flatnonzero(missed)[:100]
    ]
    growth_mb = (rss_end - rss_start) / 1e6
    free_sample = ~truth
    out = {
        "robot": robot.name,
        "seconds": seconds,
        "warmup_s": warmup_s,
        "period_ms": period_s * 1e3,
        "rate_hz": 1 / period_s,
        "scheduling": policy,
        "gc_frozen": freeze_gc,
        "wait": wait,
        "environment": {k: os.environ.get(k, "") for k in THREAD_VARIABLES},
        "commands_sent": int(n),
        "wall_s": wall,
        "achieved_hz": n / wall if wall > 0 else 0.0,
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
        "allowed_fraction": float(verdict.mean()) if n else 0.0,
        "windows": windows,
        "rss_start_mb": rss_start / 1e6,
        "rss_end_mb": rss_end / 1e6,
        "rss_growth_mb": growth_mb,
        "rss_max_growth_mb": float(rss_mb.max() - rss_start / 1e6) if n else 0.0,
        "host_steal_s": float((rec.steal[-1] - rec.steal[0]) * tick),
        "involuntary_switches": int(usage[:, 0].sum()),
        "minor_page_faults": int(usage[:, 1].sum()),
        "major_page_faults": int(usage[:, 2].sum()),
        "missed_with_host_steal": int(np.sum(missed & (steal > 0))),
        "missed_late_start": int(np.sum(missed & (late > lat))),
        "missed_long_call": int(np.sum(missed & (late <= lat))),
        "misses": misses,
        "gc_passes": timer.passes,
        "gc_seconds": timer.seconds,
        "gc_longest_us": timer.longest * 1e6,
        "verdict_every": verdict_every,
        "verdicts_checked": int(len(idx)),
        "verdicts_colliding": int(truth.sum()),
        "verdicts_near_contact": (
            int(np.sum(free_sample & (judge.distance < 0.005))) if judge is not None else 0
        ),
        "verdict_mismatches": int(np.sum(verdict[idx] == truth)),  # allowed == collides
        "false_free": int(np.sum(verdict[idx] & truth)),
        "false_alarms": int(np.sum(~verdict[idx] & ~truth)),
    }
    out["bounds"] = {
        "missed_deadlines": {"value": out["missed_deadlines"], "bound": "== 0"},
        "rss_growth_mb": {"value": growth_mb, "bound": f"< {RSS_BOUND_MB:g}"},
        "false_free": {"value": out["false_free"], "bound": "== 0"},
        "verdict_mismatches": {"value": out["verdict_mismatches"], "bound": "== 0"},
    }
    for name, b in out["bounds"].items():
        b["pass"] = bool(b["value"] < RSS_BOUND_MB if name == "rss_growth_mb" else b["value"] == 0)
    out["passed"] = all(b["pass"] for b in out["bounds"].values())
    out["series"] = {
        "commands": q,
        "allowed": verdict,
        "latency_s": lat,
        "late_s": late,
        "exact_fallback": risky,
        "rss_bytes": rss,
        "rss_every": rss_every,
    }
    return out


def format_soak(res: dict) -> str:
    """Human-readable lines of `soak_guard`'s figures."""
    lat = res["latency"]
    lines = [
        f"dlgjk bench guard --soak {res['seconds']:g} -- robot {res['robot']}, "
        f"{res['rate_hz']:g} Hz ({res['period_ms']:g} ms period, absolute deadlines), "
        f"after {res['warmup_s']:g} s warm-up",
        f"  scheduling: {res['scheduling']}; waits by {res['wait']}; gc frozen after "
        f"warm-up: {'yes' if res['gc_frozen'] else 'no'}",
        "  environment: "
        + (", ".join(f"{k}={v}" for k, v in res["environment"].items() if v) or "default"),
        f"  commands sent {res['commands_sent']:,} in {res['wall_s']:.1f} s "
        f"({res['achieved_hz']:.2f} Hz); allowed {res['allowed_fraction']:.1%}; exact "
        f"fallback {res['exact_fallback_fraction']:.1%}",
        f"  {'latency (us)':<30} {'p50':>8} {'p99':>8} {'p99.9':>8} {'max':>8}",
    ]
    for label, r in (
        ("all commands", lat),
        ("first level only", res["latency_first_level_only"]),
        ("exact fallback", res["latency_exact_fallback"]),
    ):
        lines.append(
            f"  {label:<30} {r['p50_us']:>8.0f} {r['p99_us']:>8.0f} {r['p999_us']:>8.0f} "
            f"{r['max_us']:>8.0f}"
        )
    s = res["start_lateness_us"]
    lines.append(
        f"  {'start lateness (wake-up)':<30} {s['p50_us']:>8.0f} {s['p99_us']:>8.0f} "
        f"{'':>8} {s['max_us']:>8.0f}"
    )
    lines.append(
        f"  {'window (s)':<16} {'commands':>8} {'missed':>7} {'p50':>7} {'p99':>7} "
        f"{'p99.9':>7} {'max':>7} {'RSS MB':>8}"
    )
    for w in res["windows"]:
        lines.append(
            f"  {w['from_s']:>6.0f} - {w['to_s']:<7.0f} {w['commands']:>8,} {w['missed']:>7} "
            f"{w['p50_us']:>7.0f} {w['p99_us']:>7.0f} {w['p999_us']:>7.0f} {w['max_us']:>7.0f} "
            f"{w['rss_mb']:>8.1f}"
        )
    lines.append(
        f"  RSS {res['rss_start_mb']:.1f} MB after warm-up -> {res['rss_end_mb']:.1f} MB at "
        f"the end (largest growth {res['rss_max_growth_mb']:+.2f} MB); gc passes "
        f"{res['gc_passes']}, {res['gc_seconds'] * 1e3:.1f} ms, longest "
        f"{res['gc_longest_us']:.0f} us"
    )
    lines.append(
        f"  host steal {res['host_steal_s']:.2f} s (all CPUs); loop thread: "
        f"{res['involuntary_switches']} involuntary context switches, page faults "
        f"{res['minor_page_faults']} minor, {res['major_page_faults']} major"
    )
    if res["misses"]:
        lines.append(
            f"  missed deadlines: {res['missed_late_start']} started late (lateness > "
            f"latency), {res['missed_long_call']} ran long; {res['missed_with_host_steal']} "
            "with host steal during them; the worst:"
        )
        lines.append(
            f"    {'t (s)':>8} {'latency us':>10} {'late us':>8} {'fallback':>8} "
            f"{'steal ticks':>11} {'invol. sw':>9} {'faults':>6}"
        )
        worst = sorted(res["misses"], key=lambda m: -(m["latency_us"] + m["late_us"]))
        for m in worst[:10]:
            lines.append(
                f"    {m['t_s']:>8.2f} {m['latency_us']:>10.0f} {m['late_us']:>8.0f} "
                f"{'yes' if m['exact_fallback'] else 'no':>8} {m['host_steal_ticks']:>11} "
                f"{m['involuntary_switches']:>9} {m['page_faults']:>6}"
            )
    lines.append(
        f"  verdicts: 1 command in {res['verdict_every']}, {res['verdicts_checked']:,} "
        f"checked by exact_check ({res['verdicts_colliding']:,} colliding, "
        f"{res['verdicts_near_contact']:,} free within 5 mm); false alarms "
        f"{res['false_alarms']}"
    )
    for name, b in res["bounds"].items():
        value = f"{b['value']:+.2f}" if isinstance(b["value"], float) else f"{b['value']}"
        lines.append(f"  {'PASS' if b['pass'] else 'FAIL'}  {name} = {value} (bound {b['bound']})")
    if "plot" in res:
        lines.append(f"  plot: {res['plot']}")
    return "\n".join(lines)


def plot_soak(res: dict, out_dir) -> "os.PathLike":
    """Latency of every command over the run (log scale, the exact-fallback commands
    marked, the deadline drawn, each missed deadline at its decision time since its
    release) and RSS growth over the run; written to
    `out_dir/guard_soak_latency.png`.

    Args:
      res: `soak_guard`'s result (with its `"series"`).
      out_dir: folder (created).

    Returns:
      The PNG path.
    """
    import pathlib

    from ..files import atomic_path
    from .plotting import pyplot

    plt = pyplot(to_file=True)

    s = res["series"]
    period = res["period_ms"] / 1e3
    lat = np.asarray(s["latency_s"]) * 1e3
    t = np.arange(len(lat)) * period
    risky = np.asarray(s["exact_fallback"], bool)
    fig, (ax, bx) = plt.subplots(
        2, 1, figsize=(10, 6), sharex=True, layout="constrained", height_ratios=(3, 1)
    )
    ax.scatter(t[~risky], lat[~risky], s=1, color="0.55", label="first level only")
    ax.scatter(t[risky], lat[risky], s=1, color="k", label="exact fallback")
    deadline = f"{res['period_ms']:g} ms deadline"
    miss = (np.asarray(s["late_s"]) * 1e3 + lat) > res["period_ms"]
    ax.scatter(
        t[miss],
        (np.asarray(s["late_s"]) * 1e3 + lat)[miss],
        s=3,
        marker="x",
        color="r",
        label="missed: decision time after release",
    )
    ax.axhline(res["period_ms"], color="r", ls="--", lw=1, label=deadline)
    ax.set_yscale("log")
    ax.set_ylabel("Guard.allow latency (ms)")  # misses: time since release
    ax.set_title(
        f"{res['robot']}: {res['commands_sent']:,} commands at {res['rate_hz']:g} Hz, "
        f"{res['missed_deadlines']} missed; {res['scheduling']}"
    )
    ax.legend(loc="upper right", markerscale=6)
    rss = (np.asarray(s["rss_bytes"]) - s["rss_bytes"][0]) / 1e6
    bx.plot(np.arange(len(rss)) * s["rss_every"] * period, rss, color="k")
    bx.axhline(RSS_BOUND_MB, color="r", ls="--", lw=1)
    bx.set_ylim(min(rss.min(), 0) - 0.5, RSS_BOUND_MB * 1.1)
    bx.set_ylabel("RSS growth (MB)")
    bx.set_xlabel("time since warm-up (s)")
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "guard_soak_latency.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path
