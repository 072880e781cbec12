"""The faces: the `dlgjk` command line, the benchmarks and the figures. Nothing in the
package imports them.

Public names: `main` (the `dlgjk` command line, callable from Python with an
argument list), and the viewer's `Viewer` and `scene_state` (`dlgjk view`). They are
imported on first use, so that `python -m dlgjk_jax.tools.cli` runs the module it
names without a second copy.
"""

__all__ = ["main", "Viewer", "scene_state"]
"""The public names, for `import *` and the API reference."""
_HOMES = {"main": "cli", "Viewer": "viewer", "scene_state": "viewer"}


def __getattr__(name: str):
    """The public names, from their modules on first use (PEP 562)."""
    if name not in _HOMES:
        raise AttributeError(f"module 'dlgjk_jax.tools' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f".{_HOMES[name]}", __name__), name)
