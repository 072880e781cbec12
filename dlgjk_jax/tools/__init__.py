"""The faces beyond the command line: the 3D viewer's `Viewer` and `scene_state`
(`dlgjk view`; optional extra `view`), imported on first use.

The public names of `dlgjk_jax._src.tools`, re-exported lazily (PEP 562).
"""

from .._src.tools import __all__ as __all__


def __getattr__(name: str):
    """The public names, from `dlgjk_jax._src.tools` on first use."""
    if name not in __all__:
        raise AttributeError(f"module 'dlgjk_jax.tools' has no attribute {name!r}")
    from .._src import tools

    return getattr(tools, name)
