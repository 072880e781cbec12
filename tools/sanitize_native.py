"""Run the native kernel's tests with the kernel built under AddressSanitizer and UBSan.

Builds the extension's C++ files (setup.py's NATIVE_SOURCES) with the flags of
setup.py plus `-fsanitize=address,undefined -fno-sanitize-recover=undefined
-fno-omit-frame-pointer -g1 -O0` (unoptimised: a build of a quarter the time, and the tests
are small)
into a temporary folder, then runs the native kernels' tests marked `sanitize` (in
`TESTS`) in a child process that loads that library in place of the installed
`_gjk_native` (the sanitizer runtimes preloaded, as a Python host that was not built
with them needs). Any sanitizer report
fails the run: ASan aborts on its first error, UBSan is made fatal.

    .venv/bin/python tools/sanitize_native.py [--all] [-k EXPR] [--json] [-- PYTEST_ARGS...]

Exit code: pytest's, or 1 when a sanitizer reported (its report is printed). Needs g++.
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import json
import os
import pathlib
import subprocess
import sys
import sysconfig
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
NATIVE = ROOT / "dlgjk_jax" / "_src" / "geometry" / "native"
SANITIZE = [
    "-fsanitize=address,undefined",
    "-fno-sanitize-recover=undefined",
    "-fno-omit-frame-pointer",
    "-g1",  # line tables: reports name file and line; full debug info builds 16 % slower
    "-O0",
]
TESTS = (
    "test_native_gjk.py",
    "test_posed_signed.py",
    "test_grouped_check.py",
    "test_state_check.py",
    "test_dlnet_rounding.py",
    "test_kinematics.py",
)
"""The native kernels' test modules; their tests marked `sanitize` run against the
sanitized build (all of them with --all)."""
MARKERS = ("ERROR: AddressSanitizer", "runtime error:", "SUMMARY: UndefinedBehaviorSanitizer")

BOOT = """
import importlib.util, sys
spec = importlib.util.spec_from_file_location("dlgjk_jax._src.geometry._gjk_native", {lib!r})
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
sys.modules["dlgjk_jax._src.geometry._gjk_native"] = module
import pytest
sys.exit(pytest.main(sys.argv[1:]))
"""


def build(out: pathlib.Path) -> pathlib.Path:
    """The sanitized extension, compiled with setup.py's flags (`setup.FLAGS`): one
    object per source, compiled concurrently (one per core), then linked."""
    sys.path.insert(0, str(ROOT))
    flags = [*_setup_flags(), *SANITIZE, "-fPIC"]
    include = sysconfig.get_paths()["include"]
    includes = [f"-I{NATIVE}", "-isystem", str(NATIVE / "include"), f"-I{include}"]
    jobs = []
    for name in _setup_sources():
        obj = out / f"{name}.o"
        cmd = ["g++", *flags, *includes, "-c", str(NATIVE / f"{name}.cc"), "-o", str(obj)]
        jobs.append((obj, cmd))
    with concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        for done in pool.map(lambda job: subprocess.run(job[1], check=True), jobs):
            del done
    lib = out / ("_gjk_native" + sysconfig.get_config_var("EXT_SUFFIX"))
    objects = [str(obj) for obj, _ in jobs]
    subprocess.run(["g++", *flags, "-shared", *objects, "-o", str(lib)], check=True)
    return lib


def _setup_flags() -> list[str]:
    """setup.py's FLAGS without running its setup() (the one place they are written)."""
    text = (ROOT / "setup.py").read_text()
    scope: dict = {}
    start = text.index("FLAGS = ")
    stop = text.index("\n\n", start)
    exec(compile("import platform\n" + text[start:stop], "setup.py", "exec"), scope)  # noqa: S102
    return list(scope["FLAGS"])


def _setup_sources() -> tuple[str, ...]:
    """setup.py's NATIVE_SOURCES, the extension's C++ files (the one place they are named)."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NATIVE_SOURCES":
            return tuple(ast.literal_eval(node.value))
    raise RuntimeError("setup.py names no NATIVE_SOURCES")


def runtime(name: str) -> str:
    """Path of a sanitizer runtime (libasan.so, libubsan.so) of the compiler."""
    return subprocess.run(
        ["g++", f"-print-file-name={name}"], capture_output=True, text=True, check=True
    ).stdout.strip()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-k", default=None, help="pytest -k expression")
    parser.add_argument("--all", action="store_true", help="every test, not only `sanitize`")
    parser.add_argument("--json", action="store_true", help="print a JSON summary line")
    parser.add_argument("pytest_args", nargs="*", help="more pytest arguments (after --)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="dlgjk-asan-") as tmp:
        lib = build(pathlib.Path(tmp))
        env = dict(os.environ)
        env["LD_PRELOAD"] = f"{runtime('libasan.so')}:{runtime('libubsan.so')}"
        env["ASAN_OPTIONS"] = "detect_leaks=0:abort_on_error=1"  # Python's own leaks aside
        env["UBSAN_OPTIONS"] = "print_stacktrace=1:halt_on_error=1"
        env["DLGJK_NATIVE"] = "1"
        env["DLGJK_SANITIZED"] = "1"  # the tests leave out the pure-JAX reference (helpers)
        pytest_args = [
            "-q",
            "-p",
            "no:cacheprovider",
            "-p",
            "no:xdist",
            *(str(ROOT / "tests" / name) for name in TESTS),
        ]
        if not args.all:
            pytest_args += ["-m", "sanitize"]
        if args.k:
            pytest_args += ["-k", args.k]
        pytest_args += args.pytest_args
        child = subprocess.run(
            [sys.executable, "-c", BOOT.format(lib=str(lib)), *pytest_args],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
        )
    output = child.stdout + child.stderr
    reported = [m for m in MARKERS if m in output]
    rc = child.returncode or (1 if reported else 0)
    if rc or not args.json:
        print(output[-20000:])
    summary = {
        "exit_code": rc,
        "sanitizer_reports": reported,
        "seconds": round(time.perf_counter() - start, 1),
        "pytest_tail": output.strip().splitlines()[-1] if output.strip() else "",
    }
    print(
        json.dumps(summary)
        if args.json
        else f"sanitized native kernel tests: exit {rc}, reports {reported or 'none'}, "
        f"{summary['seconds']} s ({summary['pytest_tail']})"
    )
    return rc


if __name__ == "__main__":
    sys.exit(main())
