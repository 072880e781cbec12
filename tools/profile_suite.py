"""Where the test suite's time goes: wall time and XLA compile time per test module.

Runs pytest (any arguments; default: the whole suite, `-q -n 2`) with this file as a
plugin in every worker: a `jax.monitoring` listener sums JAX's compile events
(`/jax/core/compile/backend_compile_duration`, tracing and lowering) per test, and each
worker writes its sums to a temporary folder. Then it prints, per module, the worker
time (seconds a worker spent in its tests), the backend compile and the trace + lower
time, and the totals; with `--functions N`, the N compiled functions (JAX's names, such
as `jit(signed_kernel)`) of most backend compile time, with their compile counts; with
`--tests N`, the N tests of most backend compile time. It also counts the persistent
compilation cache's hits and writes (JAX's cache events; JAX names a write a "miss")
and its misses, with the seconds spent writing (JAX's private `compiler._cache_write`,
called after every miss and returning early for a program under
`DLGJK_CACHE_MIN_COMPILE_SECONDS`, wrapped where this JAX has it).
Compiles in child processes (notebook kernels, `dlgjk` run as a subprocess, the
sanitized child) are in the worker time but not in the compile columns.

    .venv/bin/python tools/profile_suite.py [--top 30] [--functions N] [--tests N] [--json]
        [-- PYTEST_ARGS...]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
COMPILE = "/jax/core/compile/backend_compile_duration"
LOWER = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
)
OUT_VAR = "DLGJK_PROFILE_SUITE_DIR"
FUNCTION, COUNT = "compile:", "compiles:"  # event prefixes of the per-function sums
CACHE_EVENTS = {
    "/jax/compilation_cache/cache_hits": "cache hits",
    "/jax/compilation_cache/cache_misses": "cache writes",  # recorded as it writes
}
MISSES, WRITE_S = "cache misses", "cache write s"

# -- the plugin, in each pytest process (loaded with -p profile_suite) ----------------------

_sums: collections.Counter = collections.Counter()
_current: list = [None]


def pytest_configure(config):
    import jax.monitoring

    def listen(event, duration, fun_name=None, **_):
        if _current[0] is not None:
            _sums[(_current[0], event)] += duration
            if event == COMPILE:  # and per compiled function, as `--functions` lists them
                _sums[(_current[0], f"{FUNCTION}{fun_name}")] += duration
                _sums[(_current[0], f"{COUNT}{fun_name}")] += 1

    jax.monitoring.register_event_duration_secs_listener(listen)

    def count(event, **_):
        if _current[0] is not None and event in CACHE_EVENTS:
            _sums[(_current[0], CACHE_EVENTS[event])] += 1

    jax.monitoring.register_event_listener(count)
    _time_cache_writes()


def _time_cache_writes() -> None:
    """Wraps JAX's `compiler._cache_write` (private; skipped where this JAX lacks it) to
    count the cache's misses and the seconds spent writing, per test."""
    from jax._src import compiler

    write = getattr(compiler, "_cache_write", None)
    if write is None:
        return

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return write(*args, **kwargs)
        finally:
            if _current[0] is not None:
                _sums[(_current[0], MISSES)] += 1
                _sums[(_current[0], WRITE_S)] += time.perf_counter() - start

    compiler._cache_write = timed


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _current[0] = item.nodeid
    start = time.perf_counter()
    try:
        return (yield)
    finally:
        _sums[(item.nodeid, "wall")] += time.perf_counter() - start
        _current[0] = None


def pytest_sessionfinish(session):
    folder = os.environ.get(OUT_VAR)
    if folder:
        name = os.environ.get("PYTEST_XDIST_WORKER", "main")
        rows = [[node, event, value] for (node, event), value in _sums.items()]
        pathlib.Path(folder, f"{name}.json").write_text(json.dumps(rows))


# -- the command -----------------------------------------------------------------------------


def per_module(rows, unit=lambda node: node.split("::", 1)[0]) -> dict[str, dict[str, float]]:
    """{module: {"wall", "compile", "lower"}} seconds, from the workers' (node, event, s);
    per test with `unit` the identity."""
    out: dict = collections.defaultdict(lambda: {"wall": 0.0, "compile": 0.0, "lower": 0.0})
    for node, event, value in rows:
        sums = out[unit(node)]
        if event == "wall":
            sums["wall"] += value
        elif event == COMPILE:
            sums["compile"] += value
        elif event in LOWER:
            sums["lower"] += value
    return dict(out)


def per_function(rows) -> dict[str, dict[str, float]]:
    """{compiled function: {"compile" seconds, "compiles", "modules"}} from the rows."""
    out: dict = collections.defaultdict(lambda: {"compile": 0.0, "compiles": 0, "modules": set()})
    for node, event, value in rows:
        for prefix, key in ((FUNCTION, "compile"), (COUNT, "compiles")):
            if event.startswith(prefix):
                sums = out[event.removeprefix(prefix)]
                sums[key] += value
                sums["modules"].add(node.split("::", 1)[0])
    return {name: {**v, "modules": len(v["modules"])} for name, v in out.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=30, help="modules to list (default 30)")
    parser.add_argument("--functions", type=int, default=0,
                        help="also list the N compiled functions of most compile time")  # fmt: skip
    parser.add_argument("--tests", type=int, default=0,
                        help="also list the N tests of most compile time")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("pytest_args", nargs="*", help="pytest's arguments (after --)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="dlgjk-profile-") as folder:
        env = dict(os.environ, **{OUT_VAR: folder})
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "tools"), env.get("PYTHONPATH", "")])
        start = time.perf_counter()
        rc = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "-p",
                "profile_suite",
                *(args.pytest_args or ["-q", "-n", "2"]),
            ],
            cwd=ROOT,
            env=env,
        ).returncode
        wall = time.perf_counter() - start
        rows = [
            row for f in pathlib.Path(folder).glob("*.json") for row in json.loads(f.read_text())
        ]
    modules = per_module(rows)
    functions = per_function(rows)
    totals = {key: sum(m[key] for m in modules.values()) for key in ("wall", "compile", "lower")}
    cache_keys = (*CACHE_EVENTS.values(), MISSES, WRITE_S)
    cache = {key: sum(v for _, e, v in rows if e == key) for key in cache_keys}
    if args.json:
        tests = per_module(rows, unit=lambda node: node)
        print(json.dumps({"exit_code": rc, "run_s": wall, "totals": totals, "cache": cache,
                          "modules": modules, "functions": functions, "tests": tests}))  # fmt: skip
        return rc
    print(f"{'worker s':>9} {'compile s':>9} {'lower s':>8}  module")
    ranked = sorted(modules.items(), key=lambda kv: -kv[1]["wall"])
    for name, m in ranked[: args.top]:
        print(f"{m['wall']:9.1f} {m['compile']:9.1f} {m['lower']:8.1f}  {name}")
    print(
        f"{totals['wall']:9.1f} {totals['compile']:9.1f} {totals['lower']:8.1f}  all "
        f"{len(modules)} modules; pytest exit {rc}, {wall:.0f} s wall"
    )
    print(
        f"compilation cache: {cache['cache hits']:.0f} hits, {cache[MISSES]:.0f} misses, "
        f"{cache['cache writes']:.0f} writes, {cache[WRITE_S]:.1f} s writing"
    )
    if args.functions:
        print(f"{'compile s':>9} {'compiles':>8} {'modules':>7}  compiled function")
        ranked_f = sorted(functions.items(), key=lambda kv: -kv[1]["compile"])
        for name, f in ranked_f[: args.functions]:
            print(f"{f['compile']:9.1f} {f['compiles']:8d} {f['modules']:7d}  {name}")
    if args.tests:
        print(f"{'worker s':>9} {'compile s':>9} {'lower s':>8}  test")
        tests = per_module(rows, unit=lambda node: node)
        for name, t in sorted(tests.items(), key=lambda kv: -kv[1]["compile"])[: args.tests]:
            print(f"{t['wall']:9.1f} {t['compile']:9.1f} {t['lower']:8.1f}  {name}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
