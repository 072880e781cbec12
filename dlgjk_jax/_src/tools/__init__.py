"""The faces beyond the command line: the benchmarks (`dlgjk bench`), the 3D viewer
(`dlgjk view`) and the figures. Nothing in the package's core imports them.

Public names: the viewer's `Viewer` and `scene_state`, imported on first use.
"""

__all__ = ["Viewer", "scene_state"]
"""The public names, for `import *` and the API reference."""
_HOMES = {"Viewer": "viewer", "scene_state": "viewer"}


def __getattr__(name: str):
    """The public names, from their modules on first use (PEP 562)."""
    if name not in _HOMES:
        raise AttributeError(f"module 'dlgjk_jax.tools' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f".{_HOMES[name]}", __name__), name)
