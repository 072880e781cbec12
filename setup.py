"""The one compiled part of dlgjk_jax: the native CPU lowering of `posed_gjk`.

Everything else (metadata, dependencies, packages) is in pyproject.toml; setuptools
reads this file's `ext_modules` alongside it. The extension
`dlgjk_jax._src.geometry._gjk_native` is a C++17 library of XLA FFI handlers
(dlgjk_jax/_src/geometry/native/gjk_posed.cc, posed_signed.cc for
`dlgjk_jax._src.geometry.posed_signed`, pair_bounds.cc for
`dlgjk_jax._src.geometry.pair_bounds`, grouped_check.cc for `dlgjk_jax._src.geometry.grouped`
link_poses.cc for `dlgjk_jax._src.robots.kinematics.link_poses`, dlnet_logits.cc for
`dlgjk_jax._src.learning.dlnet.logit_free`, and direct.cc, the
one-state entries of `dlgjk_jax._src.checking.state_check`) built against the vendored
XLA FFI headers (dlgjk_jax/_src/geometry/native/include), so the build needs a C++17
compiler but no
jaxlib. It is optional: without a working compiler, `pip install` prints a one-line
notice and succeeds, and `posed_gjk` runs its pure-JAX kernel
(`dlgjk_jax.backend_info()` says which).

Flags, fixed so that every build rounds alike:
  -O3 -std=c++17 -fvisibility=hidden   optimised; only the handlers and PyInit exported
  -g0                                  no debug information (Python's own flags ask for
                                       -g, which costs a fifth or more of the compile)
  -ffp-contract=off                    no fused multiply-adds: the kernel rounds every
                                       product and sum as gjk_distance.py writes it
  -march=x86-64-v2 (x86-64 only)       SSE4.2, which every x86-64 machine of the last
                                       decade has; not -march=native (wheels move)
  -pthread                             the kernel's std::thread workers
and never -ffast-math, which would reorder sums and drop the NaN and infinity tests
that the kernel's rules rely on.
"""

import os
import platform
from concurrent.futures import ThreadPoolExecutor

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

NATIVE = "dlgjk_jax/_src/geometry/native"
NATIVE_HEADERS = (
    "bounds_math",
    "dlnet_math",
    "epa_math",
    "ffi_batch",
    "gjk_math",
    "grouped_math",
    "kinematics_math",
    "posed_query",
)
NATIVE_SOURCES = (
    "grouped_check",
    "posed_signed",
    "gjk_posed",
    "link_poses",
    "pair_bounds",
    "dlnet_logits",
    "direct",
)
"""The extension's C++ files, the longest to compile first (they compile side by side)."""
FLAGS = ["-O3", "-g0", "-std=c++17", "-fvisibility=hidden", "-ffp-contract=off", "-pthread"]
if platform.machine().lower() in ("x86_64", "amd64"):
    FLAGS.append("-march=x86-64-v2")


class OptionalBuildExt(build_ext):
    """build_ext that turns a failed or impossible build into a one-line notice."""

    def run(self):
        try:
            super().run()
        except Exception as err:  # no compiler at all: distutils raises before compiling
            self._notice(err)

    def build_extension(self, ext):
        try:
            _compile_in_parallel(self.compiler)
            super().build_extension(ext)
        except Exception as err:
            self._notice(err)

    def copy_extensions_to_source(self):  # editable installs: only what was built
        try:
            super().copy_extensions_to_source()
        except Exception as err:
            self._notice(err)

    @staticmethod
    def _notice(err):
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        print(
            f"dlgjk_jax: native GJK kernel not built ({first}); posed_gjk will use the "
            "pure-JAX kernel. Reinstall with a C++17 compiler (g++) to get it."
        )


def _compile_in_parallel(compiler):
    """Make `compiler.compile` compile its sources side by side, one g++ per core, the
    longest first (`NATIVE_SOURCES`' order): the same commands and objects, in the
    same order, as one after the other; only the wall time changes."""
    one_by_one = compiler.compile
    rank = {os.path.normpath(f"{NATIVE}/{name}.cc"): i for i, name in enumerate(NATIVE_SOURCES)}

    def compile(sources, *args, **kwargs):
        if len(sources) < 2:
            return one_by_one(sources, *args, **kwargs)
        first = sorted(sources, key=lambda source: rank.get(os.path.normpath(source), len(rank)))
        with ThreadPoolExecutor(min(len(sources), os.cpu_count() or 1)) as pool:
            built = pool.map(lambda source: one_by_one([source], *args, **kwargs), first)
            objects = dict(zip(first, built, strict=True))
        return [obj for source in sources for obj in objects[source]]

    compiler.compile = compile


setup(
    ext_modules=[
        Extension(
            "dlgjk_jax._src.geometry._gjk_native",
            sources=[f"{NATIVE}/{name}.cc" for name in NATIVE_SOURCES],
            depends=[
                *(f"{NATIVE}/{name}.h" for name in NATIVE_HEADERS),
                f"{NATIVE}/include/xla/ffi/api/api.h",
                f"{NATIVE}/include/xla/ffi/api/c_api.h",
                f"{NATIVE}/include/xla/ffi/api/ffi.h",
            ],
            include_dirs=[NATIVE],
            language="c++",
            # the vendored headers as system headers: their warnings are not ours
            extra_compile_args=FLAGS + ["-isystem", f"{NATIVE}/include"],
            extra_link_args=["-pthread"],
            optional=True,
        )
    ],
    cmdclass={"build_ext": OptionalBuildExt},
)
