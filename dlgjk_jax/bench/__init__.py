"""The benchmarks of `dlgjk bench`: each a function that measures and returns a typed,
frozen record of its figures (`BenchResult`: `to_json()` is what `--json` prints,
`text()` the table), imported on first use.

The public names of `dlgjk_jax._src.bench`, re-exported lazily (PEP 562).
"""

from .._src.bench import __all__ as __all__


def __getattr__(name: str):
    """The public names, from `dlgjk_jax._src.bench` on first use."""
    if name not in __all__:
        raise AttributeError(f"module 'dlgjk_jax.bench' has no attribute {name!r}")
    from .._src import bench

    return getattr(bench, name)
