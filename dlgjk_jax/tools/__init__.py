"""The faces: the `dlgjk` command line, the benchmarks and the figures. Nothing in the
package imports them.

Public names: `main` (the `dlgjk` command line, callable from Python with an
argument list), and the viewer's `Viewer` and `scene_state` (`dlgjk view`).
"""

from .cli import main as main
from .viewer import Viewer as Viewer
from .viewer import scene_state as scene_state

__all__ = [
    "main",
    "Viewer",
    "scene_state",
]
"""The public names (explicit re-exports above), for `import *` and the API reference."""
